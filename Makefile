# The two commands of the README. Each one does all its set-up on a fresh machine.
#   make train   - make .venv, install facl-nav in it, train FACL on FusedNavigation-v1,
#                  write the model and plots to runs/fused
#   make test    - make .venv, install everything the tests need in it, run the test suite
#
# Every target runs in the virtual environment $(VENV), made by $(PYTHON) -m venv, so it
# works where the system Python refuses pip installs (PEP 668, "externally-managed-
# environment") as well as where it does not, and never installs into the system Python.
# Variables: PYTHON (the Python >= 3.10 that makes the environment), VENV, STEPS, SEED, OUT.
# The environment is made once and refreshed when pyproject.toml changes; `make clean-venv`
# removes it.
PYTHON ?= python3
VENV ?= .venv
OUT ?= runs/fused
# The README's training budget; `facl-nav train --steps` defaults to 60,000 (a quick run).
STEPS ?= 300000
SEED ?= 0

VENV_PY := $(VENV)/bin/python
PIP := $(VENV_PY) -m pip install -q --disable-pip-version-check

.PHONY: venv install install-dev train test lint clean-venv

venv: $(VENV)/.made

# A virtual environment with pip (an existing one is used as it is), or a plain message
# saying what is missing.
$(VENV)/.made:
	@set -e; \
	if [ -e "$(VENV)" ]; then \
	  if "$(VENV_PY)" -m pip --version >/dev/null 2>&1; then \
	    echo "make: using the virtual environment $(VENV)"; touch "$@"; exit 0; \
	  fi; \
	  echo "make: $(VENV) exists but has no working Python with pip; remove it" \
	    "(make clean-venv) and run make again" >&2; \
	  exit 1; \
	fi; \
	command -v "$(PYTHON)" >/dev/null 2>&1 || { \
	  echo "make: no '$(PYTHON)' found. Install Python >= 3.10, or run make PYTHON=/path/to/python3" >&2; \
	  exit 1; }; \
	"$(PYTHON)" -c 'import sys; sys.exit(sys.version_info < (3, 10))' || { \
	  echo "make: facl-nav needs Python >= 3.10; '$(PYTHON)' is $$("$(PYTHON)" -V 2>&1)." \
	    "Run make PYTHON=python3.11 (or another Python >= 3.10)" >&2; \
	  exit 1; }; \
	if "$(PYTHON)" -c 'import venv, ensurepip' >/dev/null 2>&1; then \
	  echo "make: making the virtual environment $(VENV) ($(PYTHON) -m venv)"; \
	  "$(PYTHON)" -m venv "$(VENV)" || { rm -rf "$(VENV)"; exit 1; }; \
	elif "$(PYTHON)" -m virtualenv --version >/dev/null 2>&1; then \
	  echo "make: $(PYTHON) has no venv module; making $(VENV) with virtualenv"; \
	  "$(PYTHON)" -m virtualenv -q "$(VENV)" || { rm -rf "$(VENV)"; exit 1; }; \
	else \
	  v=$$("$(PYTHON)" -c 'import sys; print("%d.%d" % sys.version_info[:2])'); \
	  echo "make: $(PYTHON) cannot make a virtual environment: its venv module (with" \
	    "ensurepip) is not installed. On Debian or Ubuntu: sudo apt install python3-venv" \
	    "(or python$$v-venv), then run make again. Elsewhere: install Python from" \
	    "python.org, or pip install virtualenv." >&2; \
	  exit 1; \
	fi; \
	"$(VENV_PY)" -m pip --version >/dev/null 2>&1 || { \
	  echo "make: $(VENV) was made without pip. On Debian or Ubuntu: sudo apt install" \
	    "python3-venv, then run make again" >&2; \
	  rm -rf "$(VENV)"; exit 1; }; \
	touch "$@"

# What `make train` needs: facl-nav alone (FACL, the envs, the plots).
$(VENV)/.installed: pyproject.toml $(VENV)/.made
	$(PIP) -e .
	@touch $@

# What `make test` needs: every extra and the test tools. torch first, as exactly 2.13.0,
# so that pip takes the CPU wheel and not a CUDA build of several GB.
$(VENV)/.installed-dev: pyproject.toml $(VENV)/.made
	$(PIP) torch==2.13.0
	$(PIP) -e ".[dev]"
	@touch $@ $(VENV)/.installed

install: $(VENV)/.installed

install-dev: $(VENV)/.installed-dev

train: install
	$(VENV_PY) -m facl_nav.cli train --env facl_nav/FusedNavigation-v1 --agent facl \
		--steps $(STEPS) --seed $(SEED) --out $(OUT)

test: install-dev
	SDL_VIDEODRIVER=dummy MPLBACKEND=Agg $(VENV_PY) -m pytest -q

lint: install-dev
	$(VENV)/bin/ruff check facl_nav tests benchmarks && $(VENV)/bin/ruff format --check facl_nav tests benchmarks

clean-venv:
	rm -rf $(VENV)
