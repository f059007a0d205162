# Two commands set everything up on a fresh machine:
#   make demo   - create .venv, install, run the main job (servo safety comparison)
#   make test   - create .venv, install, run the test suite
# and: make paper (Figs. 9 and 10), make bench (speed ratios), make step (one quick rollout),
#      make docs (the docs site, Sphinx, into out/docs/).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# PyTorch's CPU-only index: PyPI's Linux torch wheel depends on several GB of CUDA libraries.
# One retry: where the index cannot be reached, pip falls back to its other sources (a local
# wheel, a mirror) within a second instead of retrying for a minute.
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
export MUJOCO_GL ?= egl

.PHONY: demo test bench paper step docs lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	# The CPU build of torch first: an unpinned torch would pull a multi-GB CUDA build.
	$(PY) -m pip install --retries 1 --index-url $(TORCH_INDEX) torch==2.13.0
	$(PY) -m pip install -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m vbpsmc_gym.compare --out out/compare

paper: $(STAMP)
	$(PY) -m vbpsmc_gym.paper --out out/paper

step: $(STAMP)
	$(PY) -m vbpsmc_gym.demo

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -n auto --maxprocesses 4 --dist loadgroup

bench: $(STAMP)
	$(PY) -m vbpsmc_gym.bench

# The docs site (docs/: Markdown pages, the API from the docstrings); warnings are errors.
docs: $(STAMP)
	# -E: every page read anew, so that a rerun reports what the last build warned about.
	$(PY) -m sphinx -W --keep-going -E -b html docs out/docs

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

clean:
	find vbpsmc_gym -name "*.nbi" -delete -o -name "*.nbc" -delete
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .hypothesis
