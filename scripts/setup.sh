#!/usr/bin/env bash
# Set up everything the demo and the tests need on a fresh Debian 12 machine (idempotent):
# QGIS 3.22 and GDAL from Debian, and a virtual environment .venv on QGIS's Python that adds the
# PyPI packages while keeping Debian's numpy and scipy (the ones QGIS uses).
set -euo pipefail
cd "$(dirname "$0")/.."

apt_packages=(qgis python3-qgis python3-numpy python3-scipy python3-matplotlib python3-venv gdal-bin xvfb)
missing=()
for p in "${apt_packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO=sudo
  echo "setup: installing ${missing[*]} from Debian" >&2
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q "${missing[@]}"
fi

PY=/usr/bin/python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv --system-site-packages .venv
fi
# keep Debian's numpy/scipy: a PyPI numpy 2 would break QGIS's compiled modules
"$PY" - > .venv/constraints.txt <<'PYEOF'
import numpy, scipy
print(f"numpy=={numpy.__version__}")
print(f"scipy=={scipy.__version__}")
if int(numpy.__version__.split(".")[0]) < 2:
    print("pyarrow<24")   # pyarrow 24 and later need numpy 2
PYEOF
stamp=.venv/.installed
want=$(cat pyproject.toml .venv/constraints.txt | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-warn-script-location -c .venv/constraints.txt -e ".[test,lint]"
  echo "$want" > "$stamp"
fi

# A second environment, isolated from Debian's packages, with the current PyPI releases
# (numpy 2, newest scipy), to prove the core on them too (tests/test_current_releases.py).
# `scripts/setup.sh --core` (what `make demo` runs) stops before it: the demo does not use it.
if [ "${1:-}" = "--core" ]; then
  exit 0
fi
if [ ! -x .venv-current/bin/python ]; then
  "$PY" -m venv .venv-current
fi
stamp=.venv-current/.installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv-current/bin/python -m pip install -q --disable-pip-version-check --no-warn-script-location --upgrade -e ".[test]"
  echo "$want" > "$stamp"
fi
