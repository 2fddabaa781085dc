# The two commands of the README. Each one does all set-up on a fresh machine.
#   make train   - install, train FACL on the fused task (FusedNavigation-v1), write the model and plots to runs/fused
#   make test    - install everything the tests need, then run the test suite
PYTHON ?= python3
OUT ?= runs/fused
STEPS ?= 300000
SEED ?= 0

.PHONY: install install-dev train test lint

install:
	$(PYTHON) -m pip install -q -e .

install-dev:
	$(PYTHON) -m pip install -q torch==2.13.0
	$(PYTHON) -m pip install -q -e ".[dev,baselines,ray]"

train: install
	$(PYTHON) -m facl_nav.cli train --env facl_nav/FusedNavigation-v1 --agent facl \
		--steps $(STEPS) --seed $(SEED) --out $(OUT)

test: install-dev
	SDL_VIDEODRIVER=dummy MPLBACKEND=Agg $(PYTHON) -m pytest -q

lint:
	ruff check facl_nav tests benchmarks && ruff format --check facl_nav tests benchmarks
