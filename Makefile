# make run   - set up .venv if needed and run the workflow on the default config (2 cores)
# make test  - set up, lint the workflow, run the test suite
# make bench - set up, run the benchmarks and print their figures
VENV ?= .venv
CORES ?= 2
STAMP := $(VENV)/.installed-stamp
BIN := $(VENV)/bin

.PHONY: setup run test bench lint clean

setup: $(STAMP)

$(STAMP): envs/setup.sh envs/requirements.txt envs/requirements-dev.txt pyproject.toml
	bash envs/setup.sh $(VENV)
	touch $@

run: setup
	$(BIN)/snakemake --cores $(CORES)

lint: setup
	$(BIN)/snakemake --lint
	$(BIN)/snakefmt --check Snakefile workflow/rules

test: lint
	$(BIN)/python -m pytest

bench: setup
	$(BIN)/python -m benchmarks

clean:
	rm -rf results .snakemake
