# Two commands: `make run` (set up, then a simulated job) and `make test`
# (set up, then the lock, lint, types, import layers and the whole test suite).
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup run test check lint format lock clean

setup:
	@bash scripts/setup.sh

run: setup
	$(BIN)/shelfmate demo --scenario all --seed 0 --log logs/shift-seed0.mcap

check: setup
	$(BIN)/python scripts/deps.py check
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/lint-imports

test: check
	$(BIN)/pytest

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# Regenerate requirements.lock from pyproject.toml (needs the package index). Pins
# already in the lock are kept; `make lock UPGRADE="numpy ruff"` moves those packages
# to their newest allowed release, `make lock UPGRADE=all` every package.
lock: setup
	$(BIN)/python scripts/deps.py lock $(if $(filter all,$(UPGRADE)),--upgrade-all,$(foreach p,$(UPGRADE),--upgrade $(p)))

clean:
	rm -rf $(VENV) out .mypy_cache .ruff_cache .pytest_cache
