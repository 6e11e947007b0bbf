"""Targeted mutation testing: would the suite notice a wrong formula or a deleted stage?

Each mutant is one textual change to a file of ``core/`` (it must match exactly once). For each,
the script copies the repository to a temporary folder, applies the change there, runs the
tests that concern it (``pytest -x``, hypothesis on its fixed CI examples), and reports the
mutant *killed* (some test failed) or *survived* (all passed: a missing test). The working tree
is never touched. Not part of ``make test`` or CI; run with ``make mutate`` (all mutants) or
``.venv/bin/python scripts/mutate.py NAME ...``.

The four mutants of issue 7 are first; the others cover the formulas of SPEC §4–§11.
A whole-tree run with mutmut is ``make mutmut`` (slow: hours).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CORE = ["tests/test_analytic.py", "tests/test_residual_classes.py", "tests/test_references.py",
        "tests/test_properties.py"]
POINTS = ["tests/test_points_thinning.py", "tests/test_crust_oracle.py"]


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    old: str
    new: str
    tests: tuple


MUTANTS = (
    Mutant("sphere-h2-sign", "core/skeleton/spheres.py",
           "t = 0.5 * h + (dist - r0) * (dist + r0) / (2.0 * h)",
           "t = -0.5 * h + (dist - r0) * (dist + r0) / (2.0 * h)", tuple(CORE)),
    Mutant("outlier-removal-deleted", "core/skeleton/crust.py",
           "crust, n_out = remove_length_outliers(xy, tri.p, tri.q, crust, params.outlier_sigma)",
           "n_out = 0", tuple(POINTS)),
    Mutant("thinning-keeps-most-bent-pair", "core/skeleton/crust.py",
           "diff = _angle_between(ang[:, i], ang[:, j])",
           "diff = np.pi - _angle_between(ang[:, i], ang[:, j])", tuple(POINTS)),
    Mutant("ring-orientation-ignored", "core/skeleton/residual.py",
           "ccw = s.ccw[s.part[a]]",
           "ccw = np.ones_like(s.ccw[s.part[a]])", tuple(CORE)),
    # more of SPEC §4-§11
    Mutant("crust-test-sign", "core/skeleton/crust.py",
           "return np.where(interior, dot <= 0, hull_crust)",
           "return np.where(interior, dot >= 0, hull_crust)", tuple(POINTS)),
    Mutant("residual-closed-min-dropped", "core/skeleton/residual.py",
           "r = np.where(ring, np.minimum(dw, per - dw), dw)",
           "r = dw", tuple(CORE)),
    Mutant("residual-between-parts-finite", "core/skeleton/residual.py",
           "return np.where(same, r, np.inf)",
           "return r", tuple(CORE)),
    Mutant("svo-sum-of-scales", "core/model.py",
           "(self.target_scale - self.source_scale)",
           "(self.target_scale + self.source_scale)", ("tests/test_residual_classes.py", "tests/test_cli.py")),
    Mutant("threshold-without-half-pi", "core/model.py",
           "return self.svo / self.metres_per_unit * math.pi / 2.0",
           "return self.svo / self.metres_per_unit * math.pi", ("tests/test_residual_classes.py", "tests/test_cli.py")),
    Mutant("outlier-limit-minus-sigma", "core/skeleton/crust.py",
           "limit = length.mean() + n_sigma * length.std()",
           "limit = length.mean() - n_sigma * length.std()", tuple(POINTS)),
    Mutant("thinning-ready-lower-of-two", "core/skeleton/crust.py",
           "ready[np.maximum(a[both], b[both])] = False",
           "ready[np.minimum(a[both], b[both])] = False", tuple(POINTS)),
    Mutant("thinning-all-at-once", "core/skeleton/crust.py",
           "ready[np.maximum(a[both], b[both])] = False",
           "pass", tuple(POINTS)),
    Mutant("arcs-not-nearest", "core/skeleton/arcs.py",
           "lower.kept_vertices[nearest]",
           "lower.kept_vertices[nearest[::-1]]", tuple(CORE)),
    Mutant("sphere-radius-flat", "core/skeleton/spheres.py",
           "radius = np.hypot(r0, t)",
           "radius = r0 + 0.0 * t", tuple(CORE)),
    Mutant("internal-becomes-external", "core/skeleton/residual.py",
           "cls[idx[inside]] = INTERNAL",
           "cls[idx[inside]] = EXTERNAL", tuple(CORE)),
    Mutant("no-local-origin", "core/levels.py",
           "local = xy - origin",
           "local = xy - 0.0 * origin", tuple(CORE)),
    Mutant("gabriel-encroachment-ignored", "core/skeleton/sampling.py",
           "hit = ok[r, j] & (d[r, j] <= half[f] * _ON_CIRCLE)",
           "hit = ok[r, j] & (d[r, j] <= 0.0 * half[f])", tuple(CORE)),
    Mutant("hull-crust-side", "core/skeleton/crust.py",
           "hull_crust = side_v * side_t >= 0",
           "hull_crust = side_v * side_t <= 0", tuple(POINTS)),
    Mutant("skeleton-not-clipped", "core/skeleton/skeleton.py",
           "outside = np.any((coords < lo) | (coords > hi), axis=1)",
           "outside = np.zeros(len(coords), dtype=bool)", tuple(CORE)),
    Mutant("branches-across-classes", "core/skeleton/branches.py",
           "through[tv] = key[se[pos[tv]]] == key[se[pos[tv] + 1]]",
           "through[tv] = True", tuple(CORE)),
    Mutant("arc-heights-swapped", "core/skeleton/arcs.py",
           "np.full(k, upper.elevation), np.full(k, lower.elevation),",
           "np.full(k, lower.elevation), np.full(k, upper.elevation),", tuple(CORE)),
    Mutant("sphere-sample-from-own-level", "core/skeleton/spheres.py",
           "dist, _ = cKDTree(upper.samples).query(c)",
           "dist, _ = cKDTree(layer.samples).query(c)", tuple(CORE)),
    Mutant("levels-merged-coarsely", "core/levels.py",
           "LEVEL_TOL = 1e-7",
           "LEVEL_TOL = 1e-3", tuple(CORE) + ("tests/test_robustness.py",)),
    Mutant("thinning-tie-to-last-pair", "core/skeleton/crust.py",
           "better = np.nan_to_num(diff, nan=-1.0) > best",
           "better = np.nan_to_num(diff, nan=-1.0) >= best", tuple(POINTS)),
)


def run_mutant(m: Mutant, python: str) -> tuple[str, float, str]:
    src = os.path.join(ROOT, m.path)
    text = open(src).read()
    if text.count(m.old) != 1:
        return "stale", 0.0, f"{m.path}: the original text occurs {text.count(m.old)} times"
    with tempfile.TemporaryDirectory(prefix="mutant-") as tmp:
        # beside a copy of ../shared, so that the tests find the shared data as usual
        work = os.path.join(tmp, "repo")
        shutil.copytree(ROOT, work, symlinks=True,
                        ignore=shutil.ignore_patterns(".venv*", ".git", "build", "dist", "demo_output",
                                                      "*.egg-info", "__pycache__", ".hypothesis",
                                                      ".pytest_cache", "mutants"))
        shared = os.path.join(os.path.dirname(ROOT), "shared")
        if os.path.isdir(shared):
            os.symlink(shared, os.path.join(tmp, "shared"))
        # the package is imported as terrain_skeleton from the copy
        pkg = os.path.join(tmp, "pkg")
        os.mkdir(pkg)
        os.symlink(work, os.path.join(pkg, "terrain_skeleton"))
        with open(os.path.join(work, m.path), "w") as fh:
            fh.write(text.replace(m.old, m.new))
        env = dict(os.environ, PYTHONPATH=pkg, CI="true", PYTHONDONTWRITEBYTECODE="1")
        t0 = time.perf_counter()
        p = subprocess.run([python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *m.tests],
                           cwd=work, env=env, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        last = [line for line in p.stdout.strip().splitlines() if line.strip()][-1:] or [""]
        if p.returncode == 0:
            return "survived", dt, last[0]
        if p.returncode == 1:
            failed = [line for line in p.stdout.splitlines() if line.startswith("FAILED")][:1]
            return "killed", dt, (failed or last)[0]
        return "error", dt, last[0]


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:])
    chosen = [m for m in MUTANTS if not names or m.name in names]
    python = os.path.join(ROOT, ".venv", "bin", "python")
    if not os.path.exists(python):
        python = sys.executable
    rows = []
    for m in chosen:
        status, dt, detail = run_mutant(m, python)
        rows.append((m.name, status, dt, detail))
        print(f"{m.name:32s} {status:9s} {dt:6.1f} s  {detail[:110]}", flush=True)
    killed = sum(r[1] == "killed" for r in rows)
    survived = [r[0] for r in rows if r[1] == "survived"]
    print(f"\n{killed} of {len(rows)} mutants killed; survivors: {', '.join(survived) or 'none'}")
    return 0 if not survived and all(r[1] == "killed" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
