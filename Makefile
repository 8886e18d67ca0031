# make demo  - the whole pipeline on bundled data (sets up .venv on first use)
# make test  - the test suite
# make setup - .venv with the core, every plugin and embodiment (editable) and the test tools

VENV        := .venv
PY          := $(VENV)/bin/python
DISTS       := $(sort $(dir $(wildcard plugins/*/pyproject.toml embodiments/*/pyproject.toml)))
STAMP       := $(VENV)/.installed
WHEELHOUSE  ?= $(HOME)/.cache/anchordream/wheels
# Headless rendering on a CPU: EGL (Mesa) works here; override with MUJOCO_GL=osmesa.
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: setup test demo bench clean pybullet-numpy

setup: $(STAMP)

$(STAMP): pyproject.toml $(addsuffix pyproject.toml,$(DISTS))
	@if [ ! -x $(PY) ]; then \
	  python="$$(scripts/find-python)" || exit 1; \
	  echo "creating $(VENV) with $$python"; \
	  "$$python" -m venv $(VENV); \
	fi
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]" $(addprefix -e ./,$(DISTS))
	@$(MAKE) --no-print-directory pybullet-numpy
	@touch $(STAMP)

# PyPI has no pybullet wheel for Python 3.12, and its sdist compiles numpy support only when
# numpy is importable at build time, which pip's isolated build hides: camera images then come
# back as Python tuples, 2-3x slower to render. Build it once without isolation into a
# wheelhouse and reuse that wheel; if the build fails, keep the slower one and say so.
pybullet-numpy:
	@if ! $(PY) -c "import pybullet, sys; sys.exit(0 if pybullet.isNumpyEnabled() else 1)" >/dev/null 2>&1; then \
	  v=$$($(PY) -c "import importlib.metadata as m; print(m.version('pybullet'))"); \
	  tag=$$($(PY) -c "import sys; print(f'cp{sys.version_info[0]}{sys.version_info[1]}')"); \
	  w=$$(ls $(WHEELHOUSE)/pybullet-$$v-$$tag-*.whl 2>/dev/null | head -1); \
	  if [ -z "$$w" ]; then \
	    echo "building pybullet $$v with numpy support into $(WHEELHOUSE) (once, about 4 minutes)"; \
	    $(PY) -m pip wheel --quiet --no-deps --no-build-isolation --no-binary pybullet --no-cache-dir \
	      -w $(WHEELHOUSE) "pybullet==$$v" >/dev/null 2>&1 \
	    && w=$$(ls $(WHEELHOUSE)/pybullet-$$v-$$tag-*.whl 2>/dev/null | head -1); \
	  fi; \
	  if [ -n "$$w" ]; then $(PY) -m pip install --quiet --force-reinstall --no-deps "$$w"; \
	  else echo "warning: could not build pybullet with numpy; PyBullet renders stay 2-3x slower"; fi; \
	fi

test: setup
	$(PY) -m pytest $(PYTEST_ARGS)

demo: setup
	$(VENV)/bin/anchordream demo

bench: setup
	@for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
