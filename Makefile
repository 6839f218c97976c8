# Two commands for a newcomer: `make demo` (the main job on the bundled data) and `make test`.
VENV ?= .venv
PY := $(VENV)/bin/python
# Given on the command line only (`make demo OUT=DIR DATA=DIR`): an OUT or DATA exported for something else is not
# taken. DATA: the real walking recordings, when they are not in ../shared/data/walking.
OUT = results
DATA =

# The package's ament index entries live under the venv prefix after `pip install .`.
export AMENT_PREFIX_PATH := $(abspath $(VENV))
# Keep test and demo traffic on this machine and out of Fast DDS shared-memory files.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export FASTDDS_BUILTIN_TRANSPORTS ?= UDPv4

ACTIVATE_MARK := \# ncd_ros: the ament index of this environment (added by make setup)

SOURCES := Makefile setup.py setup.cfg package.xml $(shell find ncd_ros config launchers resource -type f -o -type l)

.PHONY: setup test demo bench bags figures lint readme-check clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.txt $(SOURCES)
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	# A normal (not editable) install: an editable one silently drops the data_files (ament marker, launchers).
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --force-reinstall .
	# `source .venv/bin/activate` then sets AMENT_PREFIX_PATH too, as make does: ament_index_python and the
	# ros2 run-style launchers in .venv/lib/ncd_ros find the package outside make (bash/zsh activate only).
	grep -q '$(ACTIVATE_MARK)' $(VENV)/bin/activate || printf '%s\n' '' '$(ACTIVATE_MARK)' \
	  'case ":$${AMENT_PREFIX_PATH:-}:" in *":$$VIRTUAL_ENV:"*) ;; *) export AMENT_PREFIX_PATH="$$VIRTUAL_ENV$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH}" ;; esac' \
	  >> $(VENV)/bin/activate
	touch $@

test: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(PY) -m pytest -q

demo: setup
	$(VENV)/bin/ncd demo --out $(OUT) $(if $(DATA),--data $(DATA))

# Figures, not assertions: speed and memory of training, evaluation and the node.
bench: setup
	$(PY) scripts/bench_gait.py --markdown
	$(PY) -m pytest -q -m benchmark -s

# The data the project generates itself and ships in bags/ (the writers refuse to overwrite).
bags: setup
	mkdir -p $(OUT)
	rm -rf bags/synth_walk bags/slip_train
	$(VENV)/bin/ncd synth-walk bags/synth_walk --seconds 45 --rate 100 --seed 0 --preset normal
	$(VENV)/bin/ncd slip train -o $(OUT)/slip_model.npz --force --bag bags/slip_train --seconds 30 --seed 0

# The README's figures (docs/figures) are copies from a demo run.
figures: demo
	mkdir -p docs/figures
	cp $(OUT)/dev/protocol_a_segmentation.png docs/figures/segmentation_protocol_a.png
	cp $(OUT)/dev/protocol_a_offsets.png docs/figures/offsets_protocol_a.png
	cp $(OUT)/dev/transitions.png docs/figures/transitions_dev.png
	cp $(OUT)/synthetic/test_segmentation.png docs/figures/segmentation_synthetic.png
	cp $(OUT)/slip/trajectory.png docs/figures/slip_trajectory.png

# Every command of the README's checked blocks on fresh clones of HEAD, with and without ../shared (slow).
readme-check: setup
	$(PY) scripts/check_readme.py

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

clean:
	rm -rf build install log *.egg-info $(OUT)
