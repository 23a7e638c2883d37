# The two commands of the README: `make book` (the main job) and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin
BUDGET ?= cpu
DEVICE ?=

.PHONY: book pdf test models exercises release bench jupyter clean

$(BIN)/.installed: requirements.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -r requirements.txt
	touch $@

## make book [BUDGET=ci|cpu|full] [DEVICE=cuda]: execute every chapter, build build/html/index.html
book: $(BIN)/.installed
	$(BIN)/python -m lgp_minimal book --budget $(BUDGET) $(if $(DEVICE),--device $(DEVICE))

## make pdf: the built book (after make book) as one PDF, build/html/lgp-book.pdf (needs Chromium)
pdf: $(BIN)/.installed
	$(BIN)/python -m lgp_minimal pdf

## make test [TEST_WORKERS=n]: the whole suite (library units, notebooks through nbval at the ci
## budget, exercises), one pytest-xdist worker per core (default), each running whole files with
## one torch thread; TEST_WORKERS=0 runs it in one process. In a student release (no solutions/) the
## tests that need the solutions skip
TEST_WORKERS ?= $(shell $(PYTHON) -c "import os; print(os.cpu_count() or 1)")
test: $(BIN)/.installed
	MPLBACKEND=Agg SDL_VIDEODRIVER=dummy LGP_BUDGET=ci $(if $(filter-out 0 1,$(TEST_WORKERS)),OMP_NUM_THREADS=1) \
		$(BIN)/python -m pytest tests book $(wildcard solutions) --nbval-lax --nbval-current-env -p no:cacheprovider \
		$(if $(filter-out 0,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadfile)

## make models [BUDGET=cpu] [DEVICE=cuda]: retrain the stored models from scratch into models/
models: $(BIN)/.installed
	$(BIN)/python -m lgp_minimal models --budget $(BUDGET) $(if $(DEVICE),--device $(DEVICE))

## make exercises: regenerate exercises/ from solutions/
exercises: $(BIN)/.installed
	$(BIN)/python -m lgp_minimal exercises

## make release: zip the repository for students, without solutions/ (build/lgp-student-release.zip)
release: $(BIN)/.installed
	$(BIN)/python -m lgp_minimal release

## make bench: the benchmarks, the MLL and SGPR bounds beside GPyTorch (installs gpytorch into the venv)
bench: $(BIN)/.installed
	$(BIN)/python -m pip install -r requirements-bench.txt
	$(BIN)/python benchmarks/mll_step.py
	$(BIN)/python benchmarks/sgpr_bound.py
	$(BIN)/python benchmarks/predict_mean.py
	$(BIN)/python benchmarks/moment_matching.py
	$(BIN)/python benchmarks/cem_action.py

## make jupyter: JupyterLab at the repository root (book/, exercises/ and your copies in work/)
jupyter: $(BIN)/.installed
	$(BIN)/jupyter lab --ServerApp.root_dir=.

clean:
	rm -rf build results
