# The two set-up commands of the README: `make demo` (the main job, small default) and `make test`.
PYTHON ?= python3
.PHONY: setup demo test lint

setup:
	bash scripts/setup.sh

demo: setup
	crl-bench run --method crl --task objectnav --out runs/demo

test: setup
	$(PYTHON) -m pytest -q tests
	ruff check crl_bench tests benchmarks leaderboard

lint:
	ruff check crl_bench tests benchmarks leaderboard
