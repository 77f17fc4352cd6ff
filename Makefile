# smach_introspection developer tasks. `make help` lists them.
# Everything a fresh Debian 12 machine needs is installed by `make setup`; a second
# run only checks (a few seconds at most).

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

VENV        := .venv
PY          := $(VENV)/bin/python
# Debian's interpreter, not the pyenv python3 first on PATH: only Debian's sees
# /usr/lib/python3/dist-packages (rospy, genpy, ...), via --system-site-packages.
SYSTEM_PY   := /usr/bin/python3
STAMP       := $(VENV)/.install-stamp
GEN_DIR     := src/smach_introspection
GEN_INIT    := $(GEN_DIR)/msg/__init__.py $(GEN_DIR)/srv/__init__.py
# The msg/ and srv/ directories themselves are prerequisites too: their mtime
# changes when a file is added or deleted, which a list of files cannot see.
MSG_SRC     := msg srv $(wildcard msg/*.msg srv/*.srv) package.xml tools/gen_msgs.py
# Every recipe that runs ROS tools sources this (PATH, ROS_PACKAGE_PATH, ...).
ENV         := source tools/env.sh &&
PYTEST_ARGS ?=
DEMO_ARGS   ?=
# the task of make demo / make experiment: a registered name (smach-introspection record --help)
TASK        ?= kitting
# empty: the task's own config/TASK.yaml, or config/experiment.yaml with its task replaced
CONFIG      ?=
OUT         ?= runs/$(TASK)

export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: help setup apt venv msgs test demo example experiment clean

help: ## list the targets
	@awk -F':.*## ' '/^[a-z-]+:.*## / { printf "  make %-11s %s\n", $$1, $$2 }' $(MAKEFILE_LIST)

setup: apt $(STAMP) $(GEN_INIT) ## install everything (apt, .venv, pip, messages); idempotent

apt: ## install missing Debian packages of requirements/apt.txt
	@bash tools/apt-ensure.sh requirements/apt.txt

venv: $(STAMP) ## create .venv and pip-install the package (editable) with test extras

msgs: $(GEN_INIT) ## generate Python modules for msg/ and srv/

# Order-only `| apt`: the apt check runs first, but never forces a rebuild.
$(PY): | apt
	$(SYSTEM_PY) -m venv --system-site-packages $(VENV)

# Re-run pip only when what it reads changed.
$(STAMP): pyproject.toml setup.py requirements/constraints.txt | $(PY)
	$(PY) -m pip install -q -c requirements/constraints.txt -e '.[test]'
	@$(PY) -c 'import rospy, genpy' || { echo "$(VENV) does not see Debian's ROS packages: rm -rf $(VENV) && make setup" >&2; exit 1; }
	touch $@

# Grouped target (&:): one run of the generator makes both files.
$(GEN_INIT) &: $(MSG_SRC) | $(PY)
	$(PY) tools/gen_msgs.py

# The ROS tests run alone (their nodes keep real-time rates, and a loaded machine makes
# them miss periods); the library's tests then run on UNIT_JOBS workers, a file per
# worker (--dist loadfile): the simulator's tests compare runs bit for bit with a
# module's fixture run, and once (a fresh-clone run at b2c5615) test_tool_collision's run
# differed from it with other files' tests run in between (cause not found; alone and
# in the two orders tried it passes; same suite time). Exit code 5 (no
# test selected, e.g. by PYTEST_ARGS='-k x') is no failure of either half.
UNIT_JOBS ?= 2
test: setup ## run all tests: test/integration, then test/unit on UNIT_JOBS workers; extra args: PYTEST_ARGS='-k x'
	$(ENV) $(PY) -m pytest --durations=10 test/integration $(PYTEST_ARGS) || [ $$? -eq 5 ]
	$(ENV) $(PY) -m pytest -n $(UNIT_JOBS) --dist loadfile --durations=10 test/unit $(PYTEST_ARGS) || [ $$? -eq 5 ]

demo: setup ## TASK's experiment (default kitting) if its models are missing, live runs under roslaunch, a summary; QUICK=1 smaller; DEMO_ARGS='--runs 2 gui:=true'
	$(ENV) OPENBLAS_NUM_THREADS=1 $(VENV)/bin/smach-introspection demo --task $(TASK) $(if $(filter-out 0 no false,$(QUICK)),--quick) $(DEMO_ARGS)

example: setup ## roslaunch smach_introspection example.launch (the example task); args: EXAMPLE_ARGS='steps:=20'
	$(ENV) roslaunch smach_introspection example.launch $(EXAMPLE_ARGS)

experiment: setup ## TASK's experiment end to end (resumable): TASK=kitting CONFIG=config/experiment.yaml OUT=runs/TASK
	OPENBLAS_NUM_THREADS=1 $(VENV)/bin/smach-introspection experiment --task $(TASK) $(if $(CONFIG),--config $(CONFIG)) --out $(OUT)

clean: ## remove .venv, generated messages, build output and caches
	rm -rf $(VENV) build $(GEN_DIR)/msg $(GEN_DIR)/srv .pytest_cache src/*.egg-info
	find . -name __pycache__ -type d -not -path './.git/*' -prune -exec rm -rf {} +
