# gripflow: `make demo` and `make test` work from an empty checkout.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# LeRobot 0.6.1 needs Python >= 3.12 and torch < 2.12: it lives in its own venv, used only by the compatibility tests
LEROBOT_VENV  := .venv-lerobot
LEROBOT_STAMP := $(LEROBOT_VENV)/.installed
PYTHON312     ?= PYENV_VERSION=3.12.1 python3.12

.PHONY: demo test venv bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# the CPU wheel of torch on this machine; a bare `torch` would pull a CUDA build
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	# compile the collector's and the labeller's numba kernels once (cached beside them; about 20 s)
	$(BIN)/python -c "from gripflow.collectors.warm import warm_up; warm_up()"
	$(BIN)/python -c "from gripflow.labelers.labeller import warm_up_all; warm_up_all()"
	touch $(STAMP)

$(LEROBOT_STAMP):
	$(PYTHON312) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/pip install -q --upgrade pip || $(LEROBOT_VENV)/bin/pip install -q --upgrade pip
	# lerobot pulls a CUDA build of torch, about 3 GB from PyPI. A dropped download is resumed, then the whole
	# install retried: the wheels already fetched come back from pip's cache, so a retry costs only what was lost
	for try in 1 2 3 4; do \
	  $(LEROBOT_VENV)/bin/pip install -q --resume-retries 20 'lerobot[dataset]==0.6.1' && break; \
	  if [ $$try -eq 4 ]; then echo "lerobot: the install failed 4 times (see above); rerun make test" >&2; exit 1; fi; \
	  echo "lerobot: install try $$try failed; retrying in 30 s" >&2; sleep 30; \
	done
	touch $(LEROBOT_STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/gripflow demo --out demo

test: $(STAMP) $(LEROBOT_STAMP)
	HF_HUB_OFFLINE=1 $(BIN)/python -m pytest -q tests

bench: $(STAMP)
	$(BIN)/python benchmarks/collect.py --json .bench/collect.json

clean:
	rm -rf $(VENV) $(LEROBOT_VENV) demo .bench .pytest_cache
