# Two commands: `make demo` runs the project's main job, `make test` the whole
# suite. Both set up what they need (.venv with python3.11, the pinned
# requirements, the three packages in editable mode, ros2_ws built by colcon)
# and skip what is already done.

PYTHON ?= python3.11
VENV   := .venv
BIN    := $(abspath $(VENV))/bin
STAMPS := .stamps
PKGS   := oal_description oal_gait oal_driver oal_tracking oal_control oal_sim oal_bringup
PKG_SRC := $(shell find $(PKGS) config -type f \( -name '*.py' -o -name '*.xml' -o -name '*.cfg' -o -name '*.yaml' -o -name '*.urdf' \) -not -path '*/__pycache__/*' 2>/dev/null)
export PATH := $(BIN):$(PATH)
# the suite runs on 2 worker processes (pytest-xdist), each test file on one worker so a file's
# module fixtures (a demo run, a study) run once; each worker claims its own ROS domain (tests/conftest.py)
PYTEST_WORKERS ?= 2
PYTEST_ARGS ?=
DEMO_ARGS ?=

.PHONY: all setup ws test demo lint typecheck bench clean

all: test

setup: $(STAMPS)/venv

$(STAMPS)/venv: requirements.txt $(foreach p,$(PKGS),$(p)/setup.py $(p)/setup.cfg)
	@mkdir -p $(STAMPS)
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q -r requirements.txt
	flock $(STAMPS)/venv.lock $(VENV)/bin/python -m pip install -q --no-deps $(foreach p,$(PKGS),-e ./$(p))
	@$(VENV)/bin/python -c "import rclpy, dynamixel_sdk, rosbags" && test -x $(VENV)/bin/oal
	@touch $@

ws: $(STAMPS)/ws

# colcon builds the ament_python packages into ros2_ws/install; their console
# scripts land in install/<pkg>/lib/<pkg>/, which is what `ros2 run` executes.
# --symlink-install: the installed nodes run the source tree's code and read its config/ (robot.yaml,
# gaits, arenas, params are symlinks into config/), so the venv tools and the nodes share one robot
# description; a tree built before as plain copies (its installed robot.yaml a file, not a link) is
# removed and built anew: colcon's symlink install stops on the copied config files.
# The Makefile is a prerequisite so that a changed build recipe rebuilds.
INSTALLED_ROBOT := ros2_ws/install/oal_description/share/oal_description/config/robot.yaml
$(STAMPS)/ws: $(STAMPS)/venv $(PKG_SRC) Makefile
	@if [ -e $(INSTALLED_ROBOT) ] && [ ! -L $(INSTALLED_ROBOT) ]; then \
	  echo "ros2_ws was built as plain copies: removing ros2_ws/build and ros2_ws/install to build it with links"; \
	  rm -rf ros2_ws/build ros2_ws/install; fi
	@mkdir -p ros2_ws/log
	cd ros2_ws && flock ../$(STAMPS)/ws.lock $(BIN)/colcon --log-base log build --symlink-install --base-paths src > log/colcon-build.txt 2>&1 \
	  || { tail -n 40 log/colcon-build.txt; exit 1; }
	@tail -n 1 ros2_ws/log/colcon-build.txt
	@test -x ros2_ws/install/oal_bringup/lib/oal_bringup/oal
	@touch $@

test: $(STAMPS)/ws
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest tests -n $(PYTEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

demo: $(STAMPS)/ws
	$(BIN)/oal demo $(DEMO_ARGS)

lint: $(STAMPS)/venv
	$(BIN)/ruff check .

typecheck: $(STAMPS)/venv
	$(BIN)/mypy

bench: $(STAMPS)/ws
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(STAMPS) ros2_ws/build ros2_ws/install ros2_ws/log
