# friction_drive_axis: the two commands are `make demo` and `make test`; both build .venv first.
#
# How the package goes into .venv (measured with pip 23.2 / setuptools 68.1):
#  - code: `pip install --editable --use-pep517` (PEP 660, setuptools' import finder). The .py
#    files stay in the source tree, so tests and the console-script processes they spawn from
#    .venv/bin run edited code without a reinstall; a regular install would copy them.
#    (Without --use-pep517 pip 23 falls back to `setup.py develop`, which installs no data and
#    would put scripts in .venv/lib/friction_drive_axis, per setup.cfg [develop].)
#  - data: an editable install does NOT install data_files (PEP 660 leaves them out), so
#    `setup.py install_data --install-dir .venv` copies config/*, the ament index marker and
#    package.xml into .venv/share, as colcon does into install/. Then get_package_share_directory()
#    works with AMENT_PREFIX_PATH=.venv. They are copies: the package stamp depends on config/*,
#    so an edited or new config file is copied again (a deleted one stays until `make clean`).
#  - entry points are metadata: a new console script in setup.py needs a reinstall, which the
#    stamp's dependency on setup.py triggers (--no-deps: a few seconds).
# The requirements stamp is separate: only a change to requirements*.txt reinstalls them.

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
DEPS_STAMP := $(VENV)/.stamp-requirements
PKG_STAMP := $(VENV)/.stamp-package
PIP := $(BIN)/python -m pip --disable-pip-version-check

# Every process started from here (tests, demo, benches) keeps DDS on 127.0.0.1.
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_loopback.xml
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
unexport ROS_LOCALHOST_ONLY ROS_AUTOMATIC_DISCOVERY_RANGE ROS_STATIC_PEERS ROS_DISCOVERY_SERVER

LINT_PATHS := friction_drive_axis test launch setup.py $(wildcard bench)

.PHONY: venv test demo lint bench compiled clean

venv: $(PKG_STAMP)

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(DEPS_STAMP): requirements.txt requirements-test.txt | $(BIN)/python
	$(PIP) install -r requirements.txt -r requirements-test.txt
	touch $@

$(PKG_STAMP): $(DEPS_STAMP) setup.py setup.cfg package.xml resource/friction_drive_axis \
		$(wildcard config/*)
	$(PIP) install --no-deps --no-build-isolation --use-pep517 --editable .
	$(BIN)/python -W 'ignore:setup.py install is deprecated' setup.py --quiet \
		install_data --install-dir $(VENV) --force
	touch $(VENV)/COLCON_IGNORE  # colcon run in the repository (README) skips .venv's package.xml
	touch $@

# The MCAP TypeScript reader Foxglove uses, for test_bag_foxglove_reader.py (from the lock file;
# skipped with a warning where no npm is installed -- the test then says why it skipped).
TS_READER_STAMP := test/mcap_ts/node_modules/.stamp

$(TS_READER_STAMP): test/mcap_ts/package.json test/mcap_ts/package-lock.json
	@if command -v npm >/dev/null 2>&1; then \
		cd test/mcap_ts && npm ci --no-audit --no-fund --loglevel=error && touch node_modules/.stamp; \
	else echo "warning: no npm here; the TypeScript MCAP reader test will be skipped"; fi

test: venv $(TS_READER_STAMP)
	$(BIN)/python -m pytest

demo: venv
	$(BIN)/bringup --campaign --localhost

lint: venv
	$(BIN)/ament_flake8 $(LINT_PATHS)
	$(BIN)/ament_pep257 $(LINT_PATHS)

bench: venv compiled
	@set -e; for script in $(wildcard bench/*.py); do \
		echo "== $$script"; $(BIN)/python $$script; done
	@echo "== bench/bench_core.py, mypyc-compiled core ($(COMPILED))"
	@PYTHONPATH=$(CURDIR)/$(COMPILED) $(BIN)/python bench/bench_core.py

# The optional mypyc build of the core (setup.py: COMPILED_MODULES), as a package tree that
# PYTHONPATH puts in front of the editable install; it is rebuilt from the sources every time.
COMPILED := build/compiled
compiled: venv
	rm -rf $(COMPILED) build/mypyc
	FRICTION_DRIVE_AXIS_MYPYC=1 $(BIN)/python setup.py --quiet build --build-base build/mypyc \
		--build-lib $(COMPILED)

clean:
	rm -rf $(VENV) build install log .pytest_cache friction_drive_axis.egg-info test/mcap_ts/node_modules
	find . -name __pycache__ -type d -prune -not -path './.git/*' -exec rm -rf {} +
