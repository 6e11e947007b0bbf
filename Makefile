# The two commands of the README: `make demo` and `make test`. Both set up what they need.
# For development: `make test-fast` (the edit-test loop) and `make lint` (ruff and mypy).
SHARED ?= ../shared/data
VENV := .venv/bin

.PHONY: setup setup-core demo test zip demo-data bench bench-quick mutate mutmut

setup:
	@bash scripts/setup.sh

# the demo needs only .venv; the second environment (current releases) is for the tests
setup-core:
	@bash scripts/setup.sh --core

demo: setup-core
	@mkdir -p demo_output
	$(VENV)/terrain-skeleton data/baranja_contours_10m.gpkg --elevation-field elev -o demo_output/baranja_skeleton.gpkg
	$(VENV)/python -m terrain_skeleton.core.pictures.skeleton demo_output/baranja_skeleton.gpkg -o demo_output/baranja_skeleton.png
	@echo "demo: result in demo_output/baranja_skeleton.gpkg, picture in demo_output/baranja_skeleton.png"
	$(VENV)/terrain-generalize data/baranja_contours_10m.gpkg --elevation-field elev --target-scale 50000 -o demo_output/baranja_generalized.gpkg
	$(VENV)/python -m terrain_skeleton.core.pictures.generalize data/baranja_contours_10m.gpkg --elevation-field elev --targets 50000 250000 -o demo_output/baranja_generalized.png
	$(VENV)/terrain-dem data/baranja_contours_10m.gpkg --elevation-field elev --resolution 10 -o demo_output/baranja_dem.tif
	$(VENV)/terrain-dem data/baranja_contours_10m.gpkg --elevation-field elev --resolution 10 --cap 0 --quiet -o demo_output/baranja_tin.tif
	$(VENV)/python -m terrain_skeleton.core.pictures.dem demo_output/baranja_dem.tif demo_output/baranja_tin.tif --contours data/baranja_contours_10m.gpkg -o demo_output/baranja_dem.png
	@echo "demo: DEM in demo_output/baranja_dem.tif (plain TIN: baranja_tin.tif), picture in demo_output/baranja_dem.png"
	$(VENV)/python -m terrain_skeleton.core.pictures.structure demo_output/baranja_skeleton.gpkg --dem demo_output/baranja_dem.tif -o demo_output/baranja_structure.png
	@echo "demo: structure lines (layers valleys, ridges of baranja_skeleton.gpkg) over the DEM's hillshade in demo_output/baranja_structure.png"
	@echo "demo: generalized contours in demo_output/baranja_generalized.gpkg, picture in demo_output/baranja_generalized.png"

test: setup
	QT_QPA_PLATFORM=offscreen $(VENV)/python -m pytest -q

.PHONY: test-fast lint

# the edit-test loop: the suite without QGIS (marker qgis: PyQGIS, qgis_process and the desktop
# program), the large data sets and the second run on the current releases (marker slow), and
# the property tests and the fuzzer on 20 new examples each instead of 60
test-fast: setup
	QT_QPA_PLATFORM=offscreen TS_HYPOTHESIS_EXAMPLES=20 TS_FUZZ_EXAMPLES=20 $(VENV)/python -m pytest -q -m "not qgis and not slow"

lint: setup
	$(VENV)/ruff check .
	$(VENV)/mypy

demo-data:
	gdalwarp -q -overwrite -t_srs EPSG:32634 -tr 10 10 -r bilinear $(SHARED)/dem/baranja_dem.tif /tmp/baranja_utm34.tif
	rm -f data/baranja_contours_10m.gpkg
	gdal_contour -q -a elev -i 10 -off 0.5 -f GPKG -nln contours /tmp/baranja_utm34.tif data/baranja_contours_10m.gpkg

zip:
	/usr/bin/python3 scripts/build_zip.py

# `make bench-quick`: the DEM benchmark takes its slow peers (v.surf.rst, v.surf.bspline,
# invdistnn) from its cache's last full run and marks those rows; ours and the plain TIN run twice
bench-quick:
	$(MAKE) bench DEM_BENCH_ARGS="--quick --repeat 2"

# `make bench-dem`: the DEM benchmark alone, every peer afresh (GRASS v.surf.rst takes most of
# it); `make bench-dem-quick`: the slow peers taken from the cache's last full run, the rest run
.PHONY: bench-dem bench-dem-quick
bench-dem: setup
	$(VENV)/python -m pip install -q --disable-pip-version-check -c .venv/constraints.txt -e ".[bench]"
	$(VENV)/python scripts/bench_dem.py $(DEM_BENCH_ARGS)

bench-dem-quick:
	$(MAKE) bench-dem DEM_BENCH_ARGS="--quick --repeat 2"

bench: setup
	$(VENV)/python -m pip install -q --disable-pip-version-check -c .venv/constraints.txt -e ".[bench]"
	$(VENV)/python scripts/benchmark.py --peers $(BENCH_ARGS)
	$(VENV)/python scripts/bench_dem.py $(DEM_BENCH_ARGS)
	$(VENV)/python scripts/bench_structure.py
	$(VENV)/python scripts/bench_generalize.py

# Mutation testing (not in make test / CI): the targeted mutants of scripts/mutate.py, a few
# minutes; `make mutmut` runs mutmut over core/ (pip install '.[mutation]' first; hours).
mutate: setup
	$(VENV)/python scripts/mutate.py

mutmut: setup
	$(VENV)/pip install -q 'mutmut>=2.4,<3'
	@# mutmut 2 counts only exit status 1 as a kill; a mutant that breaks the import makes pytest
	@# exit 2, hence the sh -c wrapper
	CI=true $(VENV)/mutmut run --paths-to-mutate core/ --runner "sh -c '$(VENV)/python -m pytest -x -q -p no:cacheprovider tests/test_analytic.py tests/test_residual_classes.py tests/test_references.py tests/test_points_thinning.py tests/test_properties.py tests/test_cli.py || exit 1'"
	$(VENV)/mutmut results
