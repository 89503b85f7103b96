# Contact Forecast: every command a user or CI runs.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test lint test-lts bench-model train evaluate real-data venv clean extension batch demo bench

# The Blender-facing tests (the tests of contact_forecast_addon/), also run on the LTS bpy wheels
# (Blender 4.2 and 4.5).
BLENDER_TESTS := tests/contact_forecast_addon
LTS_BPY := 4.2.0 4.5.4

$(STAMP): requirements-dev.txt pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-dev.txt
	@touch $(STAMP)

venv: $(STAMP)

test: lint
	$(PY) -m pytest -q tests

# ruff (pyflakes, pycodestyle, import order) and pylint's duplicate-code check over the sources.
lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pylint --disable=all --enable=duplicate-code --min-similarity-lines=8 --score=n \
	  contact_forecast_addon model tests

# One venv per LTS wheel under build/; numpy < 2 as those wheels need, and no PyTorch: there the Blender
# suite runs on the add-on's numpy engine, as a user's Blender does (the bpy 5.0 venv keeps torch).
test-lts:
	@set -e; for v in $(LTS_BPY); do \
	  venv=build/bpy-$$v; \
	  if [ ! -f $$venv/.installed-numpy ]; then \
	    $(PYTHON) -m venv $$venv; \
	    $$venv/bin/python -m pip install --quiet --upgrade pip; \
	    $$venv/bin/python -m pip install --quiet "bpy==$$v" "numpy>=1.26,<2" pytest; \
	    $$venv/bin/python -m pip uninstall --quiet --yes torch; \
	    touch $$venv/.installed-numpy; \
	  fi; \
	  echo "== bpy $$v =="; \
	  $$venv/bin/python -m pytest -q -p no:cacheprovider $(BLENDER_TESTS); \
	done

bench-model: $(STAMP)
	$(PY) -m model.bench

# The demo: a generated room with stairs, a chair and a table, a rig walking toward the chair, a
# headless forecast with the shipped weights; writes demo_out/demo.blend and rendered PNG frames,
# and fails when the forecast breaks the demo's promises (see demo_out/demo_report.json).
demo: $(STAMP)
	zip=$$($(PY) tests/build_extension.py --output-dir dist) && \
	$(PY) -m contact_forecast_addon.dev.run demo --extension "$$zip" --out demo_out

# The speed of the whole path in Blender: a ~1M-triangle scene, warm and cold forecasts step by
# step, bulk keying against per-key keyframe_insert (bench_out/bench.json).
bench: $(STAMP)
	zip=$$($(PY) tests/build_extension.py --output-dir dist) && \
	$(PY) -m contact_forecast_addon.dev.run bench --extension "$$zip" --out bench_out

# The versioned zip users install with Install from Disk: dist/<id>-<version>.zip, built and validated
# by Blender's extension CLI from the bpy wheel.
extension: $(STAMP)
	$(PY) tests/build_extension.py --output-dir dist

# The batch command on .blend files, with the extension built from this tree:
#   make batch BATCH_ARGS="'shots/*.blend' --out results/ --render"
batch: $(STAMP)
	zip=$$($(PY) tests/build_extension.py --output-dir dist) && \
	$(PY) contact_forecast_addon/batch.py --extension "$$zip" $(BATCH_ARGS)

# The shipped `lite` weights from scratch on this 2-core CPU, from the synthetic world and the real CMU
# training clips in scenes fitted around them, each filling half of every epoch (the fitted clips are
# four scenes of the same 26 minutes, 58 % of it one salsa couple; the synthetic world alone teaches its
# own walk), with body changes (mirror, scale, proportions) and locomotion at 0.85x and 1.15x speed.
# Stage 1 (eq. 7) in the facing frame, then 150 steps more with the peak term at the true contact
# point; stage 2 (its loss on the distance itself): first 9 epochs without contacts, then from there 8
# epochs more (lr 3e-4) twice, side by side, one thread each: with contacts, on a mix of 80 % stage-1
# and 20 % true contact points (its items found once on both cores, runs/lite/motion_windows.pt), the
# network starting as the one without (model/motion_net.py, start_as_ablation), and without, the
# w/o-contact ablation with the identical recipe and steps; then each one's pose gain chosen on the CMU
# validation split (model/calibrate.py). Every stage resumes from its last checkpoint, so running
# `make train` again continues it; runs/lite/wall.txt gets each stage's wall time. Wall time on this
# 2-core CPU, one uninterrupted run from scratch (model/weights/MODEL_CARD.md): stage 1 15 min, the peak
# term 5 min, stage-1 contact points of stage 2's 15,871 windows 30 min on both cores, stage 2 without
# contacts 9 min, the two runs on from it 12 min, the pose gains under 1 min: 72 min (80 with the data).
DATA ?= data/synthetic
CMU ?= ../shared/data/cmu
REAL ?= data/cmu
RUN ?= runs/lite
FITTED ?= data/cmu_fitted
MIX := --data $(DATA) --data $(FITTED) --share 0.5,0.5 --speed-copies 0.85,1.15
TRAIN := $(PY) -m model.train --config lite --num-points 2048 --resume --no-progress $(MIX)
STAGE1 := --stage contact --facing --batch-size 8 --stride 10 --epochs 1 --epoch-windows 4800 --threads 2
MOTION := --stage motion --batch-size 64 --stride 30 --motion-distance l2
STAGE2 := $(MOTION) --epochs 9
TUNE := $(MOTION) --epochs 8 --lr 3e-4 --threads 1
BASE := $(RUN)/base/motion_nocontact.safetensors
MIXED := --contacts mix --mix-fraction 0.8 --contact-weights $(RUN)/peak/contact.safetensors
CALIBRATE := $(PY) -m model.calibrate --data $(REAL):val:10 --threads 2
train: $(STAMP) $(FITTED)/index.json $(REAL)/index.json
	@test -f $(DATA)/index.json || $(PY) -m model.data.synthetic --out $(DATA) --sequences 300 --seed 0
	@mkdir -p $(RUN); date -u +"== make train started %FT%TZ" | tee $(RUN)/wall.txt
	t=$$(date +%s); $(TRAIN) --out $(RUN) $(STAGE1) && \
	  echo "== stage 1 (contact): $$(( $$(date +%s) - t )) s" | tee -a $(RUN)/wall.txt
	t=$$(date +%s); $(TRAIN) --out $(RUN)/peak $(STAGE1) --max-steps 150 --init $(RUN)/contact.safetensors \
	  --peak-weight 0.01 --peak-at true --lr 2e-4 && \
	  echo "== stage 1, peak term: $$(( $$(date +%s) - t )) s" | tee -a $(RUN)/wall.txt
	t=$$(date +%s); $(TRAIN) --out $(RUN) $(TUNE) $(MIXED) --prepare-only --threads 2 && \
	  echo "== stage 2, stage-1 contact points of its windows: $$(( $$(date +%s) - t )) s" | tee -a $(RUN)/wall.txt
	t=$$(date +%s); $(TRAIN) --out $(RUN)/base $(STAGE2) --no-contact --threads 2 && \
	  echo "== stage 2 without contacts, the start of both: $$(( $$(date +%s) - t )) s" | tee -a $(RUN)/wall.txt
	t=$$(date +%s); export PYTHONUNBUFFERED=1; \
	$(TRAIN) --out $(RUN) $(TUNE) $(MIXED) --init $(BASE) > $(RUN)/motion.out 2>&1 & \
	$(TRAIN) --out $(RUN) $(TUNE) --no-contact --init $(BASE) > $(RUN)/motion_nocontact.out 2>&1; \
	s=$$?; wait $$! || s=1; cat $(RUN)/motion.out $(RUN)/motion_nocontact.out; \
	echo "== stage 2 on from there, with contacts and without, side by side: $$(( $$(date +%s) - t )) s" \
	  | tee -a $(RUN)/wall.txt; exit $$s
	t=$$(date +%s); $(CALIBRATE) --motion $(RUN)/motion.safetensors --contact $(RUN)/peak/contact.safetensors && \
	$(CALIBRATE) --motion $(RUN)/motion_nocontact.safetensors && \
	  echo "== pose gains (model/calibrate.py): $$(( $$(date +%s) - t )) s" | tee -a $(RUN)/wall.txt
	mkdir -p model/weights
	cp $(RUN)/peak/contact.safetensors model/weights/contact_lite.safetensors
	cp $(RUN)/motion.safetensors model/weights/motion_lite.safetensors
	cp $(RUN)/motion_nocontact.safetensors model/weights/motion_nocontact_lite.safetensors
	@date -u +"== make train finished %FT%TZ" | tee -a $(RUN)/wall.txt

# The real CMU clips (outside the repository: CMU=<folder with INDEX.md>) as sequence files of the
# committed split (model/data/splits/cmu.json, every file checked against its SHA-256).
$(REAL)/index.json: model/data/splits/cmu.json | $(STAMP)
	@test -f $(CMU)/INDEX.md || { echo "no CMU clips at $(CMU): give their folder as CMU=..."; exit 2; }
	$(PY) -m model.data.cmu convert --root $(CMU) --out $(REAL)
real-data: $(REAL)/index.json
# The training clips in 4 scenes fitted around each (validation and test on their floor, as in $(REAL)).
$(FITTED)/index.json: model/data/splits/cmu.json | $(STAMP)
	@test -f $(CMU)/INDEX.md || { echo "no CMU clips at $(CMU): give their folder as CMU=..."; exit 2; }
	$(PY) -m model.data.cmu convert --root $(CMU) --out $(FITTED) --fitted 4

# The paper's tables and the acceptance criteria for the shipped weights on the synthetic test split
# (windows every 30 frames), beside it the previous world's ($(DATA_BEFORE), where that folder is there)
# and, where the CMU clips are at $(CMU), on the real validation and test splits (every 10 frames);
# then the world statistics, real against synthetic, and how Extend's error grows over 6 s (3 blocks,
# model/extend_eval.py) on the synthetic and real test clips of 7 s and more. Writes results/
# (Markdown, JSON, PNG).
DATA_BEFORE ?= data/synthetic_v1
evaluate: $(STAMP)
	@test -f $(DATA)/index.json || $(PY) -m model.data.synthetic --out $(DATA) --sequences 300 --seed 0
	@if [ -f $(CMU)/INDEX.md ]; then \
	  $(MAKE) --no-print-directory real-data || exit 1; \
	  real="--data $(REAL):val,test:10"; stats="--data $(REAL) --data $(REAL):walk"; long="--data $(REAL):test"; \
	else echo "no CMU clips at $(CMU) (CMU=...): the synthetic set only"; fi; \
	if [ -f $(DATA_BEFORE)/index.json ]; then before="--data $(DATA_BEFORE):test:30"; fi; \
	$(PY) -m model.evaluate --data $(DATA):test:30 $$before $$real --weights model/weights --out results \
	  --no-progress && \
	$(PY) -m model.world_stats $$stats --data $(DATA) --split train --out results && \
	$(PY) -m model.extend_eval --data $(DATA):test $$long --seconds 6 --stride 90 --weights model/weights --out results

clean:
	rm -rf build dist .pytest_cache
