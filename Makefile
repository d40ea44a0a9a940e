# sphpipe — everything installs from nothing into .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out
# Numba's JIT cache lives beside the sources (cache=True); one thread pool per run.
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache

.PHONY: demo test test-slow bench docs clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	@mkdir -p $(OUT)
	$(BIN)/sphpipe simulate scenes/dam_break.toml -o $(OUT)/dam_break.h5
	@$(BIN)/sphpipe info $(OUT)/dam_break.h5
	$(BIN)/sphpipe reconstruct $(OUT)/dam_break.h5 -o $(OUT)/dam_break_mesh
	@echo "demo output: frames in $(OUT)/dam_break.h5, surface meshes in $(OUT)/dam_break_mesh/ (PLY; surface.ply.series for ParaView)"

# Two pytest workers, one Numba thread each: two workers with two OpenMP threads each
# on a 2-core machine made single tests 20-60x slower (measured, spinning threads).
test: $(STAMP)
	NUMBA_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2 --dist loadfile

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

bench: $(STAMP)
	$(BIN)/pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/bench_fluid.py
	$(BIN)/python benchmarks/bench_reconstruct.py

docs: $(STAMP)
	$(BIN)/python -m sphpipe.scene.docs > docs/scene.md

clean:
	rm -rf $(VENV) $(OUT) .numba_cache .pytest_cache
