# Contact Forecast: every command a user or CI runs.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test test-lts bench-model venv clean

# The Blender-facing tests, also run on the LTS bpy wheels (Blender 4.2 and 4.5).
BLENDER_TESTS := tests/test_extension.py tests/test_joint_maps.py tests/test_retarget.py \
	$(wildcard tests/test_blender_*.py)
LTS_BPY := 4.2.0 4.5.4

$(STAMP): requirements-dev.txt pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-dev.txt
	@touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q tests

# One venv per LTS wheel under build/; numpy < 2 as those wheels need, torch from the pinned build.
test-lts:
	@set -e; for v in $(LTS_BPY); do \
	  venv=build/bpy-$$v; \
	  if [ ! -f $$venv/.installed ]; then \
	    $(PYTHON) -m venv $$venv; \
	    $$venv/bin/python -m pip install --quiet --upgrade pip; \
	    $$venv/bin/python -m pip install --quiet "bpy==$$v" "numpy>=1.26,<2" pytest torch==2.13.0; \
	    touch $$venv/.installed; \
	  fi; \
	  echo "== bpy $$v =="; \
	  $$venv/bin/python -m pytest -q -p no:cacheprovider $(BLENDER_TESTS); \
	done

bench-model: $(STAMP)
	$(PY) -m model.bench

clean:
	rm -rf build dist .pytest_cache
