# Two commands on a fresh machine:
#   make run   - set up .venv and serve the lab (default lab, no configuration needed)
#   make test  - set up .venv (and Debian's chromium, nginx and PostgreSQL for the tests) and run every test
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test setup test-deps chromium bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# Debian packages the tests run, installed when missing: chromium (browser tests), nginx and PostgreSQL
# (the replicas test: tests/test_app_replicas.py). The tests start their own servers on loopback ports.
test-deps:
	@missing=""; \
	test -x /usr/bin/chromium || missing="$$missing chromium"; \
	{ command -v nginx || test -x /usr/sbin/nginx; } >/dev/null 2>&1 || missing="$$missing nginx"; \
	ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || missing="$$missing postgresql"; \
	test -z "$$missing" || { \
	  echo "installing Debian's$$missing for the tests"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; }

chromium: test-deps

run: $(STAMP)
	$(BIN)/maglev-lab serve

test: $(STAMP) test-deps
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_engine.py

clean:
	rm -rf $(VENV) .numba_cache "$${XDG_CACHE_HOME:-$$HOME/.cache}/maglev-lab"
