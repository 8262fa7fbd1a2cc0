# Two commands: `make demo` and `make test`. Both build .venv on first use.
# GPU users: make test TORCH_SPEC="torch==2.13.0 --index-url https://download.pytorch.org/whl/cu128"
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-dev

.PHONY: demo test test-fast install lint browser clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# torch first, pinned, so the project's open `torch>=2.11` is already satisfied and pip fetches no CUDA build.
# The distributed extra (ray) comes too: the Ray collector test runs in CI, not only where ray happens to be.
# The Makefile is a prerequisite so an existing venv picks up a changed install line.
$(STAMP): $(BIN)/python pyproject.toml Makefile
	$(BIN)/pip install -q $(TORCH_SPEC)
	$(BIN)/pip install -q -e ".[dev,distributed]"
	touch $(STAMP)

install: $(STAMP)

# ruff first (pinned in pyproject, so CI and every machine lint alike), then the whole suite
test: lint browser
	$(BIN)/pytest

# the report's real-browser test needs a headless chromium: installed from the distribution's packages where it
# is missing and apt-get can run (root), never a browser build downloaded at run time; elsewhere the test skips
CHROMIUM_FOUND := $(shell command -v chromium || command -v chromium-browser)
browser:
ifeq ($(CHROMIUM_FOUND),)
	@if command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ]; then \
		(apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium) \
			|| echo "apt-get could not install chromium: the report's browser test will skip"; \
	else \
		echo "no chromium, and no apt-get as root to install it: the report's browser test will skip"; \
	fi
else
	@:
endif

# the inner loop (under a minute on 2 cores): every test not marked `slow`; `make test` still runs them all
test-fast: lint
	$(BIN)/pytest -m "not slow"

demo: $(STAMP)
	$(BIN)/focalad-rl demo

lint: $(STAMP)
	$(BIN)/ruff check focalad_rl envs algos tests benchmarks scripts experiments

clean:
	rm -rf $(VENV) .pytest_cache
