# make demo  - the whole pipeline on bundled data (sets up .venv on first use)
# make test  - the test suite
# make setup - .venv with the core, every plugin and embodiment (editable) and the test tools

VENV        := .venv
PY          := $(VENV)/bin/python
DISTS       := $(sort $(dir $(wildcard plugins/*/pyproject.toml embodiments/*/pyproject.toml)))
STAMP       := $(VENV)/.installed
# Headless rendering on a CPU: EGL (Mesa) works here; override with MUJOCO_GL=osmesa.
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: setup test demo bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml $(addsuffix pyproject.toml,$(DISTS))
	@if [ ! -x $(PY) ]; then \
	  python="$$(scripts/find-python)" || exit 1; \
	  echo "creating $(VENV) with $$python"; \
	  "$$python" -m venv $(VENV); \
	fi
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]" $(addprefix -e ./,$(DISTS))
	@touch $(STAMP)

test: setup
	$(PY) -m pytest $(PYTEST_ARGS)

demo: setup
	$(VENV)/bin/anchordream demo

bench: setup
	@for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
