# Two commands do all the set-up: `make run` (main job) and `make test` (tests + lint).
# Both create .venv once and install the package with its extras.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export OMP_WAIT_POLICY ?= PASSIVE
# pytest-xdist workers of `make test` / `make test-all` (whole files per worker, so a module's
# fixtures run once); `make test TEST_WORKERS=0` runs in one process. The workers share their
# numba compilations in a fresh clone (tests/numba_compile_lock.py, docs/testing.md).
TEST_WORKERS ?= auto

.PHONY: venv run test test-all lint bench bench-ddp clean

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev,rl]'
	-$(BIN)/rerun analytics disable >/dev/null 2>&1
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python -m experiments.run

lint: $(STAMP)
	$(BIN)/ruff check rhddp tests benchmarks experiments analysis conftest.py

test: $(STAMP) lint
	$(BIN)/python -m pytest -m "not slow" -q -n $(TEST_WORKERS) --dist loadfile

test-all: $(STAMP) lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_swimmer.py

# The DDP benchmark with its published peer: locuslab's mpc.pytorch (PyPI mpc 0.0.6) pins
# numpy<2 in its metadata but runs with numpy 2, so it is installed without its dependencies.
bench-ddp: $(STAMP)
	$(BIN)/pip install --quiet --no-deps 'mpc==0.0.6'
	$(BIN)/python benchmarks/bench_ddp.py --links 3 5 10 --batch 1 --peer-budget 15 --peer-max-batch 1

clean:
	rm -rf $(VENV) build *.egg-info

# Every figure of docs/results.md from the pipeline's data (finished runs are reused):
# ~40 min on 2 cores the first time (38.9 min measured: most of it the divergence study and its
# RLPy/GRL variant, resumable; docs/pipeline.md "Time per part"); finished runs are reused and
# complete multiruns not restarted (a second call: under a minute);
# `$(BIN)/python -m analysis.all --quick`: a few minutes.
.PHONY: figures
figures: $(STAMP)
	TQDM_DISABLE=1 $(BIN)/python -m analysis.all

# The analysis scripts (jupytext percent files) as .ipynb notebooks in notebooks/ (gitignored:
# the .py files are the source; README "Notebooks"). Needs the `notebooks` extra.
.PHONY: notebooks
notebooks: $(STAMP)
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev,notebooks]'
	mkdir -p notebooks
	for f in $$(grep -l '^# %%' analysis/*.py); do \
		$(BIN)/jupytext --quiet --to ipynb --output notebooks/$$(basename $$f .py).ipynb $$f; done

# Mutation testing of the decision modules (docs/testing.md; not part of `make test` or CI):
# mutmut on copies of the tree in outputs/mutation/<module>/ (rhddp/ itself is never
# mutated); results are kept, so a rerun tests only new or changed mutants.
.PHONY: mutation
mutation: $(STAMP)
	$(BIN)/python -c "import mutmut" 2>/dev/null || \
		$(BIN)/pip install --quiet -c constraints.txt -e '.[dev,mutation]'
	TQDM_DISABLE=1 $(BIN)/python tests/mutation/run.py
