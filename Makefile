# Two commands: `make run` (set up, then a simulated job) and `make test`
# (set up, then lint, types, import layers and the whole test suite).
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup run test check lint format clean

setup:
	@bash scripts/setup.sh

run: setup
	$(BIN)/shelfmate demo --scenario all --seed 0 --log logs/shift-seed0.mcap

check: setup
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/lint-imports

test: check
	$(BIN)/pytest

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) out .mypy_cache .ruff_cache .pytest_cache
