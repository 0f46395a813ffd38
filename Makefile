# AMB rotor-drop bench. `make demo` runs the main job, `make test` the test suite; both create
# or reuse .venv with the pinned packages first (make setup), so a fresh clone needs nothing else.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cat requirements.txt constraints.txt */setup.py | sha1sum | cut -c1-12)
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
# Closed bench (README, "Network"): while discovery stays on the machine, Fast DDS listens on
# loopback and shared memory only; SUBNET or a static peer opens it (amb-bench applies the same rule
# and drops this file then); a profiles file of your own is kept.
ifneq ($(filter LOCALHOST OFF,$(ROS_AUTOMATIC_DISCOVERY_RANGE)),)
ifeq ($(strip $(ROS_STATIC_PEERS)$(FASTRTPS_DEFAULT_PROFILES_FILE)$(FASTDDS_DEFAULT_PROFILES_FILE)),)
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/sim_node/config/fastdds_localhost.xml
export FASTDDS_DEFAULT_PROFILES_FILE := $(CURDIR)/sim_node/config/fastdds_localhost.xml
endif
endif
export PYTHONUNBUFFERED := 1

.PHONY: setup test demo bench colcon clean

setup: $(STAMP)

$(STAMP): requirements.txt constraints.txt amb_common/setup.py sim_node/setup.py controller_node/setup.py daq_node/setup.py
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip==26.3
	$(BIN)/python -m pip install --quiet -r requirements.txt -c constraints.txt
	$(BIN)/python -m pip install --quiet --no-deps -e amb_common -e controller_node -e sim_node -e daq_node
	@rm -f $(VENV)/.installed-*
	@touch $@
	@echo "setup: $(VENV) ready"

test: setup
	$(BIN)/python -m pytest -q -rs tests

demo: setup
	$(BIN)/amb-bench demo

bench: setup
	$(BIN)/python bench/run_all.py

colcon: setup
	cd ros_ws && ../$(BIN)/colcon build --symlink-install && ../$(BIN)/colcon test && ../$(BIN)/colcon test-result --verbose

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log
