# make demo  - the whole pipeline on bundled data (sets up .venv on first use)
# make test  - the test suite
# make setup - .venv with the core, every plugin and embodiment (editable) and the test tools,
#              at the versions constraints.txt locks
# make upgrade - re-lock constraints.txt to the newest releases, if the suite passes on them

VENV        := .venv
PY          := $(VENV)/bin/python
DISTS       := $(sort $(dir $(wildcard plugins/*/pyproject.toml embodiments/*/pyproject.toml)))
STAMP       := $(VENV)/.installed
WHEELHOUSE  ?= $(HOME)/.cache/anchordream/wheels
# Headless rendering on a CPU: EGL (Mesa) works here; override with MUJOCO_GL=osmesa.
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: setup test demo bench clean upgrade

setup: $(STAMP)

# Every package at the exact version the suite last passed with (constraints.txt, hash-checked;
# scripts/setup-venv says how, and what it does on another platform), the Debian packages the
# project needs (scripts/system-packages: installed as root or with sudo, else the apt-get line
# printed), then the project's distributions, editable. PyPI has no pybullet wheel for Python
# 3.12 and its sdist compiles numpy support only when numpy is importable at build time, which
# pip's isolated build hides (camera images then come back as Python tuples, 2-3x slower to
# render): scripts/build-pybullet builds the locked version once per version and Python into a
# wheelhouse, beside the rest of the install, and the distributions that need it come last.
PYBULLET_DISTS := $(sort $(dir $(shell grep -l '"pybullet' $(addsuffix pyproject.toml,$(DISTS)))))
OTHER_DISTS    := $(filter-out $(PYBULLET_DISTS),$(DISTS))
SETUP_FILES    := pyproject.toml $(addsuffix pyproject.toml,$(DISTS)) constraints.txt \
                  scripts/setup-venv scripts/system-packages scripts/build-pybullet

# setuptools reports every editable install as a warning wall ("Editable installation ... be
# careful with folders in your working directory"): how it installs, not a problem; only that
# message is filtered, every other warning and error still prints
$(STAMP): export PYTHONWARNINGS := ignore:Editable installation
$(STAMP): $(SETUP_FILES)
	scripts/setup-venv $(VENV) $(WHEELHOUSE) locked "$(OTHER_DISTS)" "$(PYBULLET_DISTS)"
	@touch $(STAMP)

# the newest releases in a scratch environment, the suite run there, and constraints.txt
# rewritten only when it passes; it prints what changed (make setup then brings .venv to it)
upgrade: export PYTHONWARNINGS := ignore:Editable installation
upgrade:
	scripts/upgrade $(WHEELHOUSE) "$(OTHER_DISTS)" "$(PYBULLET_DISTS)" $(PYTEST_ARGS)

# the suite runs on every core (pytest-xdist), at most 4: each worker holds its own models and
# takes whole test modules (--dist loadgroup, each test in its module's xdist_group, see
# conftest.py; robosuite's modules, which share one recording, are one group, Ray's another),
# so a fixture (seed demos, tiny models, trained runs) is built once, not once per worker
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 1); [ $$n -gt 4 ] && n=4; echo $$n)
PYTEST_ARGS  ?= -n $(TEST_WORKERS) --dist loadgroup

test: setup
	$(PY) -m pytest $(PYTEST_ARGS)

demo: setup
	$(VENV)/bin/anchordream demo --task lift

# the timing scripts; validity.py, policy.py and consistency.py are measurements of hours, and
# autoencoder_colour.py, token_reliance.py and validity_compare.py read their outputs (see README)
TIMINGS     := executors expand generate kinematics load precision render robomimic_osc robosuite_success train
bench: setup
	@for b in $(TIMINGS); do echo "== benchmarks/$$b.py"; $(PY) benchmarks/$$b.py || exit 1; done

clean:
	rm -rf $(VENV) .venv-upgrade .pytest_cache build *.egg-info
