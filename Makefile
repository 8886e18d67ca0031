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

.PHONY: setup test demo bench clean

setup: $(STAMP)

# PyPI has no pybullet wheel for Python 3.12, and its sdist compiles numpy support only when
# numpy is importable at build time, which pip's isolated build hides (camera images then come
# back as Python tuples, 2-3x slower to render). So pybullet is built once, with numpy, into a
# wheelhouse, in a build venv of its own while pip installs everything else; the distributions
# that need pybullet are installed last, from that wheel. A failed build falls back to pip's
# own (slower) build and says so.
PYBULLET_DISTS := $(sort $(dir $(shell grep -l '"pybullet' $(addsuffix pyproject.toml,$(DISTS)))))
OTHER_DISTS    := $(filter-out $(PYBULLET_DISTS),$(DISTS))

# setuptools reports every editable install as a warning wall ("Editable installation ... be
# careful with folders in your working directory"): how it installs, not a problem; only that
# message is filtered, every other warning and error still prints
$(STAMP): export PYTHONWARNINGS := ignore:Editable installation
$(STAMP): pyproject.toml $(addsuffix pyproject.toml,$(DISTS)) scripts/build-pybullet
	@if [ ! -x $(PY) ]; then \
	  python="$$(scripts/find-python)" || exit 1; \
	  echo "creating $(VENV) with $$python"; \
	  "$$python" -m venv $(VENV); \
	fi
	$(PY) -m pip install --quiet --upgrade pip
	@scripts/build-pybullet $(PY) $(WHEELHOUSE) > $(VENV)/pybullet-build.log 2>&1 & pid=$$!; \
	$(PY) -m pip install --quiet -e ".[test]" $(addprefix -e ./,$(OTHER_DISTS)) || { kill $$pid; exit 1; }; \
	wait $$pid || echo "warning: $$(tail -1 $(VENV)/pybullet-build.log); PyBullet renders stay 2-3x slower"
	# robosuite without its pin mink==0.0.5 (numpy<2, against LeRobot's numpy>=2; mink serves only
	# GR1's whole-body IK): plugins/robosuite/pyproject.toml lists robosuite's other requirements
	$(PY) -m pip install --quiet --no-deps "robosuite==1.5.2"
	$(PY) -m pip install --quiet --prefer-binary --find-links $(WHEELHOUSE) $(addprefix -e ./,$(PYBULLET_DISTS))
	@$(PY) -c "import pybullet, sys; sys.exit(0 if pybullet.isNumpyEnabled() else 1)" 2>/dev/null \
	  || echo "warning: pybullet has no numpy support; PyBullet renders stay 2-3x slower (see $(VENV)/pybullet-build.log)"
	@touch $(STAMP)

# the suite runs on every core (pytest-xdist), at most 4: each worker holds its own models and
# takes whole test modules (--dist loadgroup, each test in its module's xdist_group, see
# conftest.py; robosuite's modules, which share one recording, are one group, Ray's another),
# so a fixture (seed demos, tiny models, trained runs) is built once, not once per worker
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 1); [ $$n -gt 4 ] && n=4; echo $$n)
PYTEST_ARGS  ?= -n $(TEST_WORKERS) --dist loadgroup

test: setup
	$(PY) -m pytest $(PYTEST_ARGS)

demo: setup
	$(VENV)/bin/anchordream demo

bench: setup
	@for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
