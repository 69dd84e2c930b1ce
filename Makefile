# ZZavatar for Blender. `make demo` and `make test` set up everything they need themselves.
SHELL := bash
PYTEST_ARGS ?=
PY311 := $(shell scripts/find_python.sh 3.11)
PY313 := $(shell scripts/find_python.sh 3.13)

VENV_OLD := .venv/py311
VENV_NEW := .venv/py313
VENV_CORE := .venv/core
VENVS := $(if $(PY311),$(VENV_OLD)) $(if $(PY313),$(VENV_NEW))
DEMO_PY := $(firstword $(VENVS))
PYCORE := $(or $(PY311),$(PY313))

.PHONY: demo rigs-demo prepare-demo test extension bench venvs clean check-pythons

check-pythons:
	@if [ -z "$(PY311)" ]; then echo "WARNING: Python 3.11 not found (PATH, then pyenv): Blender 4.2 LTS is NOT tested"; fi
	@if [ -z "$(PY313)" ]; then echo "WARNING: Python 3.13 not found (PATH, then pyenv): the newest Blender is NOT tested"; fi
	@if [ -z "$(PY311)$(PY313)" ]; then echo "ERROR: neither Python 3.11 nor 3.13 found; install one (pyenv install 3.11)"; exit 1; fi

$(VENV_OLD)/.ready: requirements/blender-4.2.txt
	rm -rf $(VENV_OLD) && $(PY311) -m venv $(VENV_OLD)
	$(VENV_OLD)/bin/python -m pip install -q --upgrade pip
	$(VENV_OLD)/bin/python -m pip install -q -r $<
	touch $@

$(VENV_NEW)/.ready: requirements/blender-newest.txt
	rm -rf $(VENV_NEW) && $(PY313) -m venv $(VENV_NEW)
	$(VENV_NEW)/bin/python -m pip install -q --upgrade pip
	$(VENV_NEW)/bin/python -m pip install -q -r $<
	touch $@

$(VENV_CORE)/.ready: requirements/core.txt
	rm -rf $(VENV_CORE) && $(PYCORE) -m venv $(VENV_CORE)
	$(VENV_CORE)/bin/python -m pip install -q --upgrade pip
	$(VENV_CORE)/bin/python -m pip install -q -r $<
	touch $@

venvs: check-pythons $(addsuffix /.ready,$(VENVS))

# The bpy-free tests once, in a Python without Blender; then tests/blender (what needs bpy,
# in background mode) on every Blender whose Python was found. tests/test_suite_layout.py
# keeps every bpy-needing test in tests/blender.
test: venvs $(VENV_CORE)/.ready
	@status=0; \
	echo "=== $(VENV_CORE): everything but tests/blender, without Blender"; \
	$(VENV_CORE)/bin/python -m pytest $(PYTEST_ARGS) --ignore=tests/blender || status=1; \
	for v in $(VENVS); do \
	  echo "=== $$v: tests/blender on $$($$v/bin/python -c 'import bpy; print("Blender", bpy.app.version_string)')"; \
	  $$v/bin/python -m pytest $(PYTEST_ARGS) tests/blender || status=1; \
	done; \
	exit $$status

# Blender 4.2's bpy module cannot draw offscreen (no GPU in background mode): the demo says
# so, and the overlay picture (out/demo_overlay.png) is drawn by the 5.x venv when there is one.
demo: venvs
	$(DEMO_PY)/bin/python -m zzavatar_addon demo -o out
	$(if $(and $(PY313),$(filter-out $(VENV_NEW),$(DEMO_PY))),$(VENV_NEW)/bin/python -m zzavatar_addon overlay -o out)

# Pure Python and the bundled wheels: no toolchain.
extension: venvs
	$(DEMO_PY)/bin/python scripts/build_extension.py --output dist

bench: venvs
	$(DEMO_PY)/bin/python scripts/bench_solver.py
	$(DEMO_PY)/bin/python -m scripts.bench_kinect
	$(DEMO_PY)/bin/python scripts/bench_tracker.py
	for v in $(VENVS); do $$v/bin/python scripts/bench_session.py && $$v/bin/python scripts/bench_vmc.py || exit 1; done
	for v in $(VENVS); do $$v/bin/python scripts/bench_prepare.py || exit 1; done

clean:
	rm -rf .venv build dist out

# A Workbench still of each rigged character in ../shared/data/rigs mid-wave (CMU 13_26), in out/rigs/.
rigs-demo: venvs
	@for r in ../shared/data/rigs/metarig_male_base_mesh.glb ../shared/data/rigs/kaykit_manny/*.gltf \
	          ../shared/data/rigs/vrm1_debug_robot.vrm ../shared/data/rigs/makehuman_cmu_rig.dae; do \
	  n=$$(basename $${r%.*}); \
	  $(DEMO_PY)/bin/python -m zzavatar_addon retarget ../shared/data/bvh/cmu_13_26_wave.bvh --rig $$r \
	    -o out/rigs/$$n --render --render-frame 0.4 2>&1 | grep -E '^(error|/|\.\.)' || true; \
	done

# Avatars prepared from bare meshes (MakeHuman's base mesh and proxy, and the sample humanoid's and
# creature's skins fitted anew), each with a still of its fitted bones and one driven by the sample
# take mid-wave, in out/prepare/.
prepare-demo: venvs
	$(DEMO_PY)/bin/python -m zzavatar_addon prepare ../shared/data/meshes/makehuman_base.obj \
	  ../shared/data/meshes/makehuman_proxy741.obj sample_assets/humanoid/humanoid.obj \
	  sample_assets/creature/creature.obj \
	  -o out/prepare --render 2>&1 | grep -Ev '^(OBJ|Writing|Loaded|Fra:|Saved|Time|    )' || true
