# Two entry points of the README quick start; both set everything up first (idempotent).
VENV ?= .venv
OUT ?= demo_out
# pytest-xdist workers for make test (CI has 2 cores); files stay whole on one worker
TEST_WORKERS ?= 2

.PHONY: setup demo test bench

setup:
	@bash scripts/setup.sh

demo: setup
	$(VENV)/bin/aom demo --out $(OUT)

# pytest exits 5 when it collected no test: that must not count as success.
test:
	@AOM_SETUP_TEST=1 bash scripts/setup.sh
	@$(VENV)/bin/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; exit $$rc

bench: setup
	$(VENV)/bin/python benchmarks/run_all.py
