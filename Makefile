# UVMS workspace: one-command setup, demo, lint, tests and benchmarks.
#   make demo    set up everything (first time ~3 min), run the paper's Sec. 3 -> runs/demo/
#   make test    set up everything needed (first time ~3 min), lint, run the test suite
#   make setup   .venv + colcon build of src/ into install/   make bench  -> benchmarks/RESULTS.md
#   make campaign  the fault campaign (docs/robustness.md) -> runs/campaign/faults/
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help
MAKEFLAGS += --no-builtin-rules

# Every process the project starts discovers peers on the loopback interface only.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
BIN := $(VENV)/bin

# The venv stamp is keyed on the content of the requirement files: editing one (or a
# fresh clone) reinstalls; touching one does not.
REQUIREMENTS := requirements.txt requirements-dev.txt constraints.txt
REQ_HASH := $(shell cat $(REQUIREMENTS) | sha256sum | cut -c1-16)
VENV_STAMP := $(VENV)/.uvms-requirements-$(REQ_HASH)

# The build stamp depends on every file under src/ and config/ (mtime), and its name on
# the list of those files: adding, removing or renaming one rebuilds install/ from scratch
# (colcon never deletes stale installed files).
SRC_FILES := $(shell find src config -type f ! -path '*/__pycache__/*' ! -name '*.py[co]' \
	! -path '*.egg-info/*' ! -name '*.nb[ic]' 2>/dev/null | LC_ALL=C sort)
SRC_HASH := $(shell printf '%s\n' $(SRC_FILES) | sha256sum | cut -c1-16)
BUILD_STAMP := install/.uvms-build-$(SRC_HASH)
COLCON_BUILD := $(BIN)/colcon build --base-paths src --build-base build --install-base install \
	--event-handlers console_direct-

# Environment of the built install tree, as a user gets it: `source install/setup.bash`.
IN_INSTALL := set +u; source install/setup.bash; set -u; export PATH="$(CURDIR)/$(BIN):$$PATH";

# Modules type-checked by mypy: the math (no ROS) modules. Node modules (*_node.py) and
# ROS-side helpers are excluded in pyproject.toml ([tool.mypy] exclude).
MYPY_TARGETS := $(wildcard src/uvms_model/uvms_model src/uvms_planner/uvms_planner \
	src/uvms_allocator/uvms_allocator src/uvms_sim/uvms_sim) \
	src/uvms_msgs_py/uvms_msgs_py/names.py src/uvms_msgs_py/uvms_msgs_py/frames.py

PYTEST_ARGS ?=

.PHONY: help setup venv build lint test test-fast bench demo demo-graph campaign lock clean distclean

help:
	@sed -n '2,5p' Makefile | sed 's/^# *//'

setup: $(BUILD_STAMP)

venv: $(VENV_STAMP)

# The installer: uv (pinned, installed into the venv by pip; resolves and installs the same
# pinned set about 6x faster than pip: 34 s against 3 min 47 s on a fresh venv here), pip
# as the fallback when uv cannot be installed or fails (or with INSTALLER=pip).
INSTALLER ?= uv
UV_VERSION := 0.13.8
PIP_INSTALL := $(VPY) -m pip install --disable-pip-version-check -q
$(VENV_STAMP):
	@echo "== creating $(VENV) and installing pinned requirements ($(INSTALLER))"
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	{ if [ "$(INSTALLER)" = uv ] && $(PIP_INSTALL) uv==$(UV_VERSION) 2>&1 \
	      && $(BIN)/uv pip install --python $(VPY) -q -r requirements-dev.txt \
	         -c constraints.txt 2>&1; then :; \
	  else echo "   (pip)"; $(PIP_INSTALL) -r requirements-dev.txt -c constraints.txt 2>&1; fi; } \
	    | { grep -v 'is ignored: it is neither a file nor' || true; }
	rm -f $(VENV)/.uvms-requirements-*
	touch $@

$(BUILD_STAMP): $(VENV_STAMP) $(SRC_FILES)
	@echo "== colcon build src/ -> install/"
	@if ! ls install/.uvms-build-* >/dev/null 2>&1 || [ -n "$$(ls install/.uvms-build-* 2>/dev/null | grep -v '$(SRC_HASH)$$')" ]; then \
	    echo "   file list changed (or first build): clean build"; rm -rf build install; fi
	$(COLCON_BUILD)
	@echo "== compiling the model, planner and allocator kernels into numba's cache (about 2 minutes after a kernel change)"
	@# numba keys a cache on its own source file only, and the allocator's, the planner's and
	@# the model's batch kernels compile the model's into theirs: a newer model kernel file
	@# drops their caches. The model's actuators.py and angles.py are compiled into all of
	@# them, the model's kernels included: a newer one drops those too.
	@model="$$(ls -d install/uvms_model/lib/python*/site-packages/uvms_model)"; \
	  for src in "$$model/kernels.py" "$$model/actuators.py" "$$model/angles.py"; do \
	    find install/uvms_allocator install/uvms_planner \( -name '*.nbi' -o -name '*.nbc' \) \
	      ! -newer "$$src" -delete; \
	    find install/uvms_model -name 'batch_kernels*.nb[ic]' ! -newer "$$src" -delete; \
	  done; \
	  for src in "$$model/actuators.py" "$$model/angles.py"; do \
	    find install/uvms_model -name 'kernels.*.nb[ic]' ! -newer "$$src" -delete; \
	  done
	@# two processes, one per core: the allocator's kernels beside the model's and then the
	@# planner's (the allocator's step calls the model's evaluate; a lost cache-index entry
	@# of a concurrent write costs a recompile later, never a wrong result)
	$(IN_INSTALL) $(VPY) -c 'from uvms_model import UvmsModel; \
	    from uvms_msgs_py.paths import model_config_path; from uvms_allocator import warmup; \
	    warmup.warm_up(model=UvmsModel.from_yaml(model_config_path()))' & \
	    alloc=$$!; \
	  $(IN_INSTALL) $(VPY) -c 'from uvms_model import UvmsModel; \
	    from uvms_msgs_py.paths import model_config_path; \
	    model = UvmsModel.from_yaml(model_config_path()); model.warm_up(); \
	    import uvms_planner; uvms_planner.warm_up(model); \
	    from uvms_bringup import wire_kernels, summary; wire_kernels.warm_up(model.dof); \
	    summary.warm_up(plots=False)'; \
	  wait $$alloc
	touch $@

build: setup

lint: $(VENV_STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy $(MYPY_TARGETS)

test: setup lint
	$(IN_INSTALL) $(VPY) -m pytest $(PYTEST_ARGS)

# Unit tests only (no ROS graph, no colcon): seconds.
test-fast: setup
	$(IN_INSTALL) $(VPY) -m pytest -m 'not slow' $(PYTEST_ARGS)

bench: setup
	$(IN_INSTALL) $(VPY) benchmarks/run.py

# The paper's Section 3: the paper scenarios (literal, feasible, unforeseen fault, beyond
# redundancy, partial fault) and the energy-sensitivity variants x (UDMP Case I, Case II,
# CMP) -> runs/demo/: report.md, metrics.json, figures. The runs step the node cores in
# process (the twin: bit for bit the graph's runs, topic by topic) and, among them, one
# run goes through the real ROS graph (lockstep, four node processes: the onboard re-plan
# of paper_square_unforeseen, UDMP Case I), DEMO_JOBS jobs at once; `uvms bag compare`
# then checks the graph's bag against the twin's (runs/demo/graph_check.txt; a difference
# fails the demo).
# `make demo-graph`: every run as a ROS graph (about 13 min). docs/scenarios.md "make demo".
DEMO_OUT := runs/demo
DEMO_JOBS ?= $(shell nproc)
# longest first, so that the parallel jobs end together; the graph's run second (it is
# the longest, beside the first), beyond redundancy after the unforeseen fault, whose
# healthy plans it takes from the plan cache (the same planner parameters)
DEMO_SCENARIOS := config/scenarios/paper_square_unforeseen.yaml \
	config/scenarios/paper_square_beyond_redundancy.yaml \
	config/scenarios/paper_square_feasible.yaml config/scenarios/paper_square_partial.yaml \
	config/scenarios/paper_square_feasible_free.yaml config/scenarios/paper_square.yaml \
	config/scenarios/paper_square_feasible_cmp_blend.yaml
DEMO_JOBS_LIST := $(firstword $(DEMO_SCENARIOS)) graph $(wordlist 2,99,$(DEMO_SCENARIOS))
DEMO_GRAPH_SCENARIO := paper_square_unforeseen
DEMO_GRAPH_METHOD := udmp_partial
DEMO_REPORT = uvms report $(DEMO_OUT) --json $(DEMO_OUT)/metrics.json \
	--plots $(DEMO_OUT)/figures --markdown $(DEMO_OUT)/report.md
# One job of the demo: `graph` (the graph check's run) or a scenario file (in process).
# Every job keeps its plans in one cache: the same planner parameters are planned once.
DEMO_JOB = if [ "$$1" = graph ]; then log=$(DEMO_OUT)/logs/graph_check.log; \
	  uvms run $(DEMO_GRAPH_SCENARIO) --method $(DEMO_GRAPH_METHOD) --fault-response replan \
	    --plan-cache $(DEMO_OUT)/plans --no-progress --out $(DEMO_OUT)_graph_check > $$log 2>&1; \
	else log=$(DEMO_OUT)/logs/$$(basename $$1 .yaml).log; \
	  uvms run $$1 --in-process --plan-cache $(DEMO_OUT)/plans --no-progress \
	    --out $(DEMO_OUT) > $$log 2>&1; fi \
	|| { cat $$log; echo "make demo: $$1 failed ($$log)"; exit 255; }
DEMO_SINCE = echo "   ($$(( $$(date +%s) - $$(cat $(DEMO_OUT)/logs/start) )) s since the start)"
demo: setup
	rm -rf $(DEMO_OUT) $(DEMO_OUT)_graph_check && mkdir -p $(DEMO_OUT)/logs
	@date +%s > $(DEMO_OUT)/logs/start
	@echo "== $(words $(DEMO_SCENARIOS)) scenarios in process (the twin) and" \
	    "$(DEMO_GRAPH_SCENARIO)/$(DEMO_GRAPH_METHOD) as a ROS graph, $(DEMO_JOBS) at once"
	@$(IN_INSTALL) printf '%s\n' $(DEMO_JOBS_LIST) \
	    | xargs -P $(DEMO_JOBS) -n 1 bash -c '$(DEMO_JOB)' demo_job
	@for s in $(DEMO_SCENARIOS) graph_check; do grep -E '^== |simulated in' \
	    $(DEMO_OUT)/logs/$$(basename $$s .yaml).log; done
	@$(DEMO_SINCE)
	@echo "== the graph's run against the twin's (uvms bag compare)"
	@$(IN_INSTALL) uvms bag compare \
	    $(DEMO_OUT)_graph_check/$(DEMO_GRAPH_SCENARIO)/$(DEMO_GRAPH_METHOD)/bag \
	    $(DEMO_OUT)/$(DEMO_GRAPH_SCENARIO)/$(DEMO_GRAPH_METHOD)/bag \
	    | tee $(DEMO_OUT)/graph_check.txt
	@$(DEMO_SINCE)
	$(IN_INSTALL) $(DEMO_REPORT)
	@$(DEMO_SINCE)

# Every run of `make demo` as a ROS graph (lockstep), one after the other -> runs/demo/.
demo-graph: setup
	rm -rf $(DEMO_OUT)
	@for s in $(DEMO_SCENARIOS); do \
	    $(IN_INSTALL) uvms run $$s --out $(DEMO_OUT) || exit 1; done
	$(IN_INSTALL) $(DEMO_REPORT)

# The fault campaign of issue 14 (docs/robustness.md): in-process cells on a Dask
# LocalCluster of CAMPAIGN_JOBS workers; resumable (finished cells are kept).
CAMPAIGN ?= config/campaigns/faults.yaml
CAMPAIGN_OUT ?= runs/campaign/faults
CAMPAIGN_JOBS ?= $(shell nproc)
campaign: setup
	$(IN_INSTALL) uvms campaign $(CAMPAIGN) --out $(CAMPAIGN_OUT) --jobs $(CAMPAIGN_JOBS)

# Re-resolve the full lock after editing requirements*.txt (needs network to the registry).
lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock
	.venv-lock/bin/pip install --disable-pip-version-check -q -r requirements-dev.txt
	{ echo '# Full lock of the .venv resolved from requirements-dev.txt on this machine (pip freeze --all).'; \
	  echo '# make setup installs with -c constraints.txt so transitive versions are reproducible.'; \
	  echo '# Regenerate after changing a requirements file: make lock'; \
	  .venv-lock/bin/pip freeze --all | grep -v '^pip=='; } > constraints.txt
	rm -rf .venv-lock

clean:
	rm -rf build install log .pytest_cache .mypy_cache .ruff_cache

distclean: clean
	rm -rf $(VENV)
