# Set-up and entry points. `make test` and `make train` bootstrap .venv themselves.
#
# gym-super-mario-bros 9 and nes-py 9 need Python >= 3.13. We look for one as
# python3.13, python3, python, then pyenv's 3.13; `make test PYTHON=/path/to/python`
# overrides the search.

VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# Recursive on purpose: the search runs only when a venv must be created.
PYTHON ?= $(shell \
	for c in python3.13 python3 python; do \
		if $$c -c 'import sys; sys.exit(sys.version_info < (3, 13))' >/dev/null 2>&1; then \
			command -v $$c; exit 0; fi; \
	done; \
	p=$$(pyenv prefix 3.13 2>/dev/null | head -n 1); \
	if [ -n "$$p" ] && "$$p/bin/python3" -c 'import sys; sys.exit(sys.version_info < (3, 13))' >/dev/null 2>&1; then \
		echo "$$p/bin/python3"; fi)

.PHONY: test train bench venv clean xvfb

test: $(STAMP) xvfb
	$(VPY) -m pytest

# The window test (tests/test_window.py, evaluate.py --render) draws on Xvfb, a Debian package:
# installed here when it is missing and make runs as root, else a one-line error.
xvfb:
	@command -v Xvfb >/dev/null 2>&1 || { \
		if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
			echo "installing xvfb (apt-get): the window test needs it"; \
			apt-get install -y -q xvfb >/dev/null 2>&1 || { apt-get update -q >/dev/null && apt-get install -y -q xvfb >/dev/null; }; \
		else echo "error: the window test needs Xvfb: run 'sudo apt-get install xvfb' (Debian/Ubuntu)" >&2; exit 1; fi; }

# The paper's DDQN run on 1-1 with its settings (10,000 episodes); extra flags via ARGS="...".
train: $(STAMP)
	$(VPY) bin/train.py --variant ddqn $(ARGS)

bench: $(STAMP)
	$(VPY) bin/bench.py all

venv: $(STAMP)

$(VPY):
	@if [ -z "$(PYTHON)" ]; then \
		echo "error: no Python >= 3.13 found (tried python3.13, python3, python, pyenv 3.13); install one or run 'make test PYTHON=/path/to/python3.13'" >&2; \
		exit 1; fi
	@if ! "$(PYTHON)" -c 'import sys; sys.exit(sys.version_info < (3, 13))' >/dev/null 2>&1; then \
		echo "error: PYTHON=$(PYTHON) is not a Python >= 3.13; gym-super-mario-bros 9 and nes-py 9 need it" >&2; \
		exit 1; fi
	"$(PYTHON)" -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip

# Reinstall only when the project's metadata changes.
$(STAMP): pyproject.toml | $(VPY)
	$(VPY) -m pip install --quiet -e '.[test,sweep]'
	@touch $@

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
