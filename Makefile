# neurodyn_nav: one venv, one colcon workspace (this folder), two commands: `make demo`, `make test`.
# On Ubuntu 24.04 with ROS 2 Jazzy you may instead build with colcon in your own workspace (README).

SHELL := /bin/bash
VENV ?= .venv
PYTHON ?= $(shell for p in python3.11 python3.12 python3.13; do command -v $$p >/dev/null && { echo $$p; break; }; done)
OUT ?= out
# DDS traffic stays on this machine (never multicast off it).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export MPLBACKEND := Agg

ACTIVATE := source $(VENV)/bin/activate && source install/setup.bash
WARM := from neurodyn_nav.core import kernel; print(f'numba kernels ready in {kernel.warm():.1f} s')

.PHONY: venv build demo demo-headless test bench suite suite-dynamic figures faults soak clean

venv: $(VENV)/.installed

$(VENV)/.installed: requirements.txt
	@test -n "$(PYTHON)" || { echo 'error: need python3.11, 3.12 or 3.13 (the ROS 2 Jazzy wheels are built for them)'; exit 1; }
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt
	touch $@

# tf2_msgs and nav2_msgs come from the ROS install where it has them (apt); else they are built
# here from interfaces/ with rosidl, cmake and a C compiler (interfaces/README.md). The tests see
# the workspace the build made (BASE_PATHS).
BASE_PATHS = paths=.; test -d install/nav2_msgs && paths='. interfaces'
build: venv
	source $(VENV)/bin/activate && paths=.; \
	  if ! python -c 'import tf2_msgs.msg, nav2_msgs.action' 2>/dev/null; then \
	    if command -v cmake >/dev/null && command -v cc >/dev/null; then paths='. interfaces'; \
	    else echo 'warning: no tf2_msgs/nav2_msgs and no cmake or cc to build them: no TF, no' \
	      'Nav2 actions (docs/ros.md)'; fi; fi; \
	  AMENT_PREFIX_PATH=$${AMENT_PREFIX_PATH:-$$VIRTUAL_ENV} colcon build --base-paths $$paths \
	  --event-handlers console_cohesion+
	@# numba's cache for the source tree (tests) and the installed package (nodes): compiled
	@# once here (about 20 s the first time, 1 s after; the two at once, one per core), not by
	@# every process that starts
	$(ACTIVATE) && { python -c "$(WARM)" & (cd / && python -c "$(WARM)"); here=$$?; \
	  wait $$! && exit $$here; }

demo: build
	mkdir -p $(OUT)
	$(ACTIVATE) && python -m neurodyn_nav demo --out $(OUT)

demo-headless: build
	mkdir -p $(OUT)
	$(ACTIVATE) && python -m neurodyn_nav run install/neurodyn_nav/share/neurodyn_nav/config/scenarios/house_door_closed.yaml \
	  --json $(OUT)/house_door_closed.json --plot $(OUT)/house_door_closed.png

test: build
	source $(VENV)/bin/activate && $(BASE_PATHS); colcon test --base-paths $$paths \
	  --packages-select neurodyn_nav --return-code-on-test-failure \
	  --event-handlers console_direct+ ; rc=$$?; \
	  source $(VENV)/bin/activate && colcon test-result --verbose || rc=1; exit $$rc

bench: build
	$(ACTIVATE) && python -m neurodyn_nav bench

suite: build
	$(ACTIVATE) && python -m neurodyn_nav suite --doc docs/closed_loop.md --plot docs/figures/suite_worst.png

# The closed loop among moving things on 60 seeded worlds, both controllers (docs/dynamic.md).
suite-dynamic: build
	$(ACTIVATE) && python -m neurodyn_nav suite --dynamic --doc docs/dynamic.md \
	  --plot docs/figures/dynamic_worst.png

figures: build
	mkdir -p docs/figures
	$(ACTIVATE) && python -m neurodyn_nav figures --out docs/figures

# Long tests of faults and load (docs/robustness.md, parts 3 and 4), recorders killed 20 times
# per storage and under the load (docs/bags.md, "A killed recorder"), the house on simulated
# time at 1x and 4x (docs/ros.md, "Time"), the planner's latency and CPU on the wall clock and the
# demo's bag reproduced (docs/bags.md): not part of `make test`.
# NEURODYN_NAV_LONG=1 lets test/conftest.py collect the tests marked `long`.
faults: build
	$(ACTIVATE) && NEURODYN_NAV_LONG=1 python -m pytest -v -p no:cacheprovider -m long \
	  test/test_faults.py test/test_load.py test/test_ros_layers.py test/test_ros_obstacle_server.py \
	  test/test_ros_sim_time.py \
	  test/test_bag_kill_long.py test/test_ros_latency.py test/test_reproduce.py

# The soak, then one recording of the running system for RECORD_MINUTES (file size per minute,
# the recorder's memory, the messages lost; docs/bags.md): `make soak SOAK_RUNS=0` for it alone.
SOAK_RUNS ?= 100
SOAK_SPEED ?= 4.0
RECORD_MINUTES ?= 30
soak: build
	test "$(SOAK_RUNS)" = 0 || { $(ACTIVATE) && python -m neurodyn_nav soak --runs $(SOAK_RUNS) \
	  --speed $(SOAK_SPEED) --out $(OUT)/soak --doc docs/robustness.md; }
	$(ACTIVATE) && NEURODYN_NAV_LONG=1 NEURODYN_NAV_RECORD_MINUTES=$(RECORD_MINUTES) \
	  python -m pytest -v -s -p no:cacheprovider -m long test/test_bag_long_recording.py

clean:
	rm -rf build install log $(OUT)
