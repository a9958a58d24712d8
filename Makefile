# The two commands of the quick start: `make demo` (set up, then the main job) and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup demo test test-fast test-nans lint bench readme notebooks clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,flip,cluster]'
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(BIN)/jaxss demo --out out/demo

# Two test workers (and the processes they start: Ray workers, child processes) share compiled programs through
# JAX's persistent compilation cache, every program kept however fast its compile, per checkout in .cache/xla
# (a fresh clone starts with it empty; later runs reuse it).
PYTEST := JAX_COMPILATION_CACHE_DIR=$(CURDIR)/.cache/xla JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 \
	$(BIN)/python -m pytest -q -n 2 --dist worksteal

# The whole suite, slow tests included (CI runs this).
test: setup
	$(PYTEST)

# Without the tests marked slow, for a quicker loop while working.
test-fast: setup
	$(PYTEST) -m "not slow"

# The whole suite with NaN checks on, in the child processes and Ray workers it starts too (importing jaxss with
# JAXSS_DEBUG_NANS=1 turns them on).
test-nans: setup
	JAXSS_DEBUG_NANS=1 $(PYTEST)

lint: setup
	$(BIN)/ruff check jaxss tests experiments
	$(BIN)/ruff format --check jaxss tests experiments

# Tracer throughput by ray kind and whole frames, beside embreex and Mitsuba 3 (its LLVM variant where Debian's
# libllvm19 is installed, else its scalar variant; exits non-zero when any hit agreement is below 99.9%), and the
# refinement's cost per ray against the 16-spp grid's, the camera binning lever by lever, and the whitted frame's
# rays by kind with its mirror and glass rays beside embreex and its frames beside $(BASELINE)'s, and the BVH traversal
# lever by lever (each lever's commit imported beside this code). Each writes its JSON and its printed output (the .txt
# the README includes) to experiments/results/.
RESULTS := experiments/results
# The commit before the BVH levers of bench_bvh.py: bench_whitted.py times its frames beside this code's.
BASELINE := 88d8015
bench: setup
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python experiments/bench_tracer.py --json $(RESULTS)/bench_tracer.json --out $(RESULTS)/bench_tracer.txt
	$(BIN)/python experiments/bench_frame.py --json $(RESULTS)/bench_frame.json --out $(RESULTS)/bench_frame.txt
	$(BIN)/python experiments/bench_cores.py --xla-flags=--xla_cpu_use_fusion_emitters=false --json $(RESULTS)/bench_cores.json --out $(RESULTS)/bench_cores.txt
	$(BIN)/python experiments/profile_frame.py --param spp=1 --out $(RESULTS)/profile_frame_1spp.txt
	$(BIN)/python experiments/profile_frame.py --param spp=16 --out $(RESULTS)/profile_frame_16spp.txt
	$(BIN)/python experiments/bench_refine.py --json $(RESULTS)/bench_refine.json --out $(RESULTS)/bench_refine.txt
	$(BIN)/python experiments/bench_binning.py --json $(RESULTS)/bench_binning.json --out $(RESULTS)/bench_binning.txt
	$(BIN)/python experiments/bench_whitted.py --baseline $(BASELINE) --json $(RESULTS)/bench_whitted.json --out $(RESULTS)/bench_whitted.txt
	$(BIN)/python experiments/bench_bvh.py --json $(RESULTS)/bench_bvh.json --out $(RESULTS)/bench_bvh.txt

# The README's result tables and benchmark blocks, regenerated from the committed files in experiments/results/
# (the studies' rows and timings, the benchmarks' output); a test fails when the README differs from them.
readme: setup
	$(BIN)/jaxss report experiments/results/beyond_textures
	$(BIN)/jaxss report experiments/results/beyond_levels
	$(BIN)/jaxss report experiments/results/paper --readme-maps --readme README.md

# The notebooks executed in place in full mode (the analysis on the committed paper rows, the tour on the built-in
# scenes), their outputs and figures kept for the repository page; each is stamped with the code and inputs that
# made it, and a test fails when that stamp is not the current one.
notebooks: setup
	$(BIN)/python -m pip install --quiet -e '.[notebooks]'
	$(BIN)/python experiments/run_notebooks.py

clean:
	rm -rf out .pytest_cache .cache/xla
