# make run   - set up .venv if needed and run the workflow on the default config (2 cores)
# make test  - set up, lint the workflow and the code (ruff, mypy), run the test suite
# make bench - set up, run the benchmarks and print their figures
# make test-slurm - set up a single-node SLURM here (root or sudo) and run the ci config through it
VENV ?= .venv
CORES ?= 2
STAMP := $(VENV)/.installed-stamp
BIN := $(VENV)/bin

.PHONY: setup run test bench lint clean test-slurm

setup: $(STAMP)

$(STAMP): envs/setup.sh envs/requirements.txt envs/requirements-dev.txt pyproject.toml
	bash envs/setup.sh $(VENV)
	touch $@

run: setup
	$(BIN)/snakemake --cores $(CORES) --logger xdmap

lint: setup
	$(BIN)/snakemake --lint
	$(BIN)/snakefmt --check Snakefile workflow/rules
	$(BIN)/ruff check src workflow/scripts tests benchmarks
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest

test-slurm: setup
	$(BIN)/python -m pip install --quiet -r envs/requirements-slurm.txt
	bash envs/slurm-local.sh
	XDMAP_SLURM_TEST=1 $(BIN)/python -m pytest tests/test_slurm.py

bench: setup
	$(BIN)/python -m benchmarks

clean:
	rm -rf results .snakemake
