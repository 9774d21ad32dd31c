# Every target bootstraps .venv on first use (python3 -m venv + editable
# install with the dev and ROS extras, then every compiled kernel compiled once
# into numba's cache: ~2 min), so a fresh clone needs only `make demo` or `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# DDS stays on loopback: every run uses the project's own Fast DDS profile.
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/delta_ros/fastdds_loopback.xml
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export MPLBACKEND := Agg
OUT ?= out

.PHONY: demo test bench docs clean venv
venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev,ros]"
	$(PY) -m delta_core.warm
	touch $(STAMP)

# The main job: the 3RUS reference circle through trajectory -> IK -> controller
# -> simulated robot over DDS (sim clock), with the stepper bridge and the board
# emulator following the same joint trajectory; then the thesis's
# inverse-dynamics model comparison.  Summaries on stdout, PNGs in $(OUT)/.
demo: $(STAMP)
	mkdir -p $(OUT)
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-61} $(VENV)/bin/delta-ros run emulated --robot 3rus --duration 2 \
		--plot $(OUT)/ros_pipeline_3rus.png --record $(OUT)/ros_pipeline_3rus.mcap
	$(PY) -m delta_core.demo --out $(OUT)

test: $(STAMP)
	$(PY) -m pytest -n 2 -q tests

bench: $(STAMP)
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-71} $(PY) -m bench
	$(PY) -m bench.render

# Generated documentation: the pipeline picture, and the tables of
# docs/benchmarks.md from the last `make bench` (out/bench/results.json).
docs: $(STAMP)
	$(PY) docs/figures/pipeline.py
	$(PY) -m bench.render

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
