# Two commands on a fresh machine:  make quickstart   and   make test
# Both create .venv (pinned CPU torch + the package with its plugins) when it is missing or stale.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.intermash-installed

# Keep every cache inside the project (never in ../shared or the home folder).
CACHE := $(CURDIR)/.cache
export INTERMASH_CACHE_DIR      ?= $(CACHE)/intermash
export MPLCONFIGDIR             ?= $(CACHE)/matplotlib
export TORCHINDUCTOR_CACHE_DIR  ?= $(CACHE)/torchinductor
export XDG_CACHE_HOME           ?= $(CACHE)/xdg
# The reference assets (real robot hands; `intermash experiment zero-shot`) live beside the checkout.
export INTERMASH_SHARED_ASSETS  ?= $(abspath $(CURDIR)/../shared/assets)
export MESA_SHADER_CACHE_DIR    ?= $(CACHE)/mesa
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: install quickstart test test-all lint bench data data-v2 clean

install: $(STAMP)

$(STAMP): pyproject.toml requirements/cpu.txt requirements/constraints-cpu.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -r requirements/cpu.txt -c requirements/constraints-cpu.txt
	$(PY) -m pip install --no-build-isolation -e '.[dev,mjcf]' -c requirements/constraints-cpu.txt || \
	  $(PY) -m pip install -e '.[dev,mjcf]' -c requirements/constraints-cpu.txt
	$(PY) -m pip check
	touch $(STAMP)

quickstart: install
	$(VENV)/bin/intermash quickstart --out runs/quickstart

# Two test processes (pytest-xdist; a file's tests stay in one process so its module fixtures are built once),
# one torch thread each (tests/conftest.py).
TEST_WORKERS ?= 2

test: install
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

# Everything, slow tests included.
test-all: install
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder -m "slow or not slow"

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The shipped dataset (data/intermash-synth-v1), regenerated from scratch with its recipes; resumable (a rerun
# continues the runs in runs/data/). Two local processes per hand (--devices 2, one thread each). Time on 2 cores:
# docs/data.md.
DATASET      := intermash-synth-v1
DATA_HANDS   := allegro barrett shadow human
DATA_RECIPES := data/recipes/$(DATASET)
DATA_RUNS    := runs/data/$(DATASET)

data: install
	for h in $(DATA_HANDS); do \
	  $(VENV)/bin/intermash data synth --config $(DATA_RECIPES)/$$h.yaml --out $(DATA_RUNS)/$$h --devices 2 || exit 1; \
	done
	$(VENV)/bin/intermash data pack $(addprefix $(DATA_RUNS)/,$(DATA_HANDS)) --name $(DATASET) --out data/$(DATASET)
	$(VENV)/bin/intermash data info data/$(DATASET)

# Version 2 (data/intermash-synth-v2): v1's accepted grasps projected into the joint limits and simulated again
# (`intermash data rebuild`; resumable, its work folder in runs/data/). Time on 2 cores: docs/data.md.
data-v2: install
	$(VENV)/bin/intermash data rebuild data/$(DATASET) --out data/intermash-synth-v2 \
	  --work runs/data/intermash-synth-v2
	$(VENV)/bin/intermash data info data/intermash-synth-v2

bench: install
	$(PY) bench/hands.py

clean:
	rm -rf $(CACHE) runs .pytest_cache
