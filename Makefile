# sphpipe — everything installs from nothing into .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out
# Numba's JIT cache lives beside the sources (cache=True); one thread pool per run.
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache

.PHONY: demo test test-slow bench docs clean scenes golden system-deps paraview-check

# apt-get as root, or through sudo without a password
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo -n)

# Off-screen rendering needs EGL and Mesa's software OpenGL (sphpipe/render/offscreen.py).
# Installed with apt when missing and we may (root, or sudo without a password).
system-deps:
	@if ldconfig -p | grep -q 'libEGL.so.1' && ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; then :; \
	elif command -v apt-get >/dev/null; then \
	  echo "installing libegl1 libgl1-mesa-dri for off-screen rendering"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq libegl1 libgl1-mesa-dri >/dev/null; \
	else echo "warning: no libEGL found and no apt-get: install EGL + Mesa (or OSMesa) to render"; fi

$(STAMP): pyproject.toml constraints.txt | system-deps
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

# The whole pipeline on the default scene, 2 s of it (61 frames at 30 fps) at scale 0.75
# (16,000 particles): frames, meshes, PNGs and a movie, the surfaces two frames at a time.
# Sized to stay under 5 minutes on 2 cores from nothing (install and empty Numba cache
# included) beside another job; README gives the measured times.
DEMO_SECONDS ?= 2.0
DEMO_SCALE ?= 0.75
demo: $(STAMP)
	$(BIN)/sphpipe run scenes/dam_break.toml -o $(OUT)/dam_break --scale $(DEMO_SCALE) \
	  --set simulation.duration=$(DEMO_SECONDS) --workers 2
	@echo "demo: particles $(OUT)/dam_break/dam_break.h5 (ParaView: dam_break.xdmf),"
	@echo "      meshes $(OUT)/dam_break/meshes/ (ParaView: surface.vtu.series; Blender: sphpipe reconstruct --format ply),"
	@echo "      images $(OUT)/dam_break/png/, movie: $(OUT)/dam_break/png/movie.mp4"

# Every scene end to end, one folder each (out/scenes/NAME/), as tasks on a local Dask
# cluster sized to the cores; out/scenes/batch.json indexes the runs and a second
# make scenes does only what is missing. BATCH passes options on, e.g.
# make scenes BATCH="--scale 0.5" or BATCH="--scheduler tcp://head:8786" (docs/batch.md).
BATCH ?=
scenes: $(STAMP)
	$(BIN)/sphpipe batch scenes/*.toml -o $(OUT)/scenes $(BATCH)

# Golden images are regenerated on purpose only (then review and commit tests/golden/).
golden: $(STAMP)
	$(BIN)/python tests/golden_cases.py

# Two pytest workers, one Numba thread each: two workers with two OpenMP threads each
# on a 2-core machine made single tests 20-60x slower (measured, spinning threads).
test: $(STAMP)
	NUMBA_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2 --dist loadfile

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

# ParaView itself (pvpython, Debian's python3-paraview: installed with apt when missing
# and we may) opens a coarse run's .xdmf with its default reader (a vertex cell per
# particle, every array, a time step per frame) and its surfaces' surface.vtu.series
# (triangles, every vertex array, a time step per mesh). Not part of make test (CI has
# no ParaView).
paraview-check: $(STAMP)
	@command -v pvpython >/dev/null || { echo "installing python3-paraview for pvpython"; \
	  $(SUDO) apt-get install -y -qq --no-install-recommends python3-paraview >/dev/null; }
	$(BIN)/sphpipe simulate scenes/dam_break.toml -o $(OUT)/paraview_check/dam_break.h5 \
	  --scale 0.25 --set simulation.duration=0.1 --no-progress
	pvpython --force-offscreen-rendering tests/paraview/check_outputs.py $(OUT)/paraview_check/dam_break.xdmf
	$(BIN)/sphpipe reconstruct $(OUT)/paraview_check/dam_break.h5 -o $(OUT)/paraview_check/meshes \
	  --no-progress
	pvpython --force-offscreen-rendering tests/paraview/check_outputs.py \
	  $(OUT)/paraview_check/meshes/surface.vtu.series

bench: $(STAMP)
	$(BIN)/pip install --quiet -c constraints.txt -e '.[bench]'
	$(BIN)/python benchmarks/bench_fluid.py
	$(BIN)/python benchmarks/bench_elastic.py
	$(BIN)/python benchmarks/bench_rigid.py
	$(BIN)/python benchmarks/bench_phase.py
	$(BIN)/python benchmarks/bench_phase_edit.py
	$(BIN)/python benchmarks/bench_reconstruct.py
	$(BIN)/python benchmarks/bench_vs_splishsplash.py
	$(BIN)/python benchmarks/bench_scaling.py
	$(BIN)/python benchmarks/bench_walls.py
	$(BIN)/python benchmarks/bench_batch.py
	$(BIN)/python benchmarks/bench_shared_machine.py

docs: $(STAMP)
	$(BIN)/python -m sphpipe.scene.docs > docs/scene.md

clean:
	rm -rf $(VENV) $(OUT) .numba_cache .pytest_cache

# Blender itself (bpy, Blender as a Python module, from PyPI: a large wheel, so not part of
# make test) imports surface.usdc: tests/test_usd.py's Blender test, skipped without bpy.
.PHONY: test-blender
test-blender: $(STAMP)
	$(BIN)/pip install --quiet -c constraints.txt bpy
	NUMBA_NUM_THREADS=1 $(BIN)/python -m pytest -q tests/test_usd.py -k blender -rs
