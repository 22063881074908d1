# Two commands set everything up on a fresh machine: `make demo` and `make test`.
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PYTHON ?= python3

.PHONY: demo test test-all bench docs clean gnn gnn-figures

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/flighttest demo

# make test: everything but the campaign, over two workers; make test-all: then the campaign.
test: $(STAMP)
	$(PY) -m pytest -q -n 2 -m "not campaign" --durations=15

test-all: test
	$(PY) -m pytest -q -n 2 -m campaign --durations=15

bench: $(STAMP)
	for b in bench/*.py; do echo "== $$b"; $(PY) $$b --quick || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache

docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict

# The optional GNN extra (torch CPU build, PyTorch Geometric; docs/gnn.md), then Figs. A.4 / A.5.
GNN_STAMP := $(VENV)/.gnn-installed
$(GNN_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,docs,gnn]'
	touch $(GNN_STAMP)

gnn: $(GNN_STAMP)

gnn-figures: $(GNN_STAMP)
	OMP_NUM_THREADS=1 $(PY) bench/gnn_figures.py
	OMP_NUM_THREADS=1 $(PY) bench/gnn_figures.py --loss permutation
