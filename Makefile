# The project's commands. `make run` and `make test` create .venv from environment.txt when it is missing.
VENV    := .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-from-environment-txt
NOTEBOOKS := $(sort $(wildcard notebooks/[0-9][0-9]_*.ipynb))
export MUJOCO_GL ?= egl
# where the sites and the student copies are built; on a read-only checkout, a writable folder elsewhere
BUILD_DIR ?= build
# one line (make's own, as its error), before Sphinx or nbgrader would fail with a report of theirs, where a
# folder cannot be written
writable = $(if $(shell mkdir -p $(1) 2>/dev/null && touch $(1)/.written 2>/dev/null && rm -f $(1)/.written && echo yes),,\
  $(error cannot write $(1)/ (a read-only tree?): give BUILD_DIR a writable folder (make $(or $(MAKECMDGOALS),$@) BUILD_DIR=/tmp/build)))

.PHONY: setup run test lint unit notebooks unit-and-notebooks site student student-site lab results-text benchmark random-agent-results noisy-tv-results minatar-results minatar-scale-results minatar-causes-results atari-results enduro-results minatar-differentiable-results minatar-differentiable-tuning tabletop-tuning tabletop-results tabletop-plain-tuning tabletop-setups-tuning tabletop-setups clean

setup: $(STAMP)

# uv installs the pinned wheels side by side where pip takes them one at a time; it reads none of pip's configuration,
# so the folder of local wheels that pip is given (PIP_FIND_LINKS: where the CPU build of torch lies) is given to it.
# Nothing is compiled to bytecode up front: each module is compiled when first imported, and its .pyc kept (this
# overrides PYTHONDONTWRITEBYTECODE, which would have every process compile torch anew); the venv's tens of thousands
# of files are more than any run imports.
UV := uv==0.13.15
export UV_FIND_LINKS ?= $(PIP_FIND_LINKS)
unexport PYTHONDONTWRITEBYTECODE
$(STAMP): environment.txt pyproject.toml
	test -x $(PYTHON) || python3 -m venv $(VENV)
	$(PYTHON) -m pip install --quiet $(UV)
	$(VENV)/bin/uv pip install --quiet --python $(PYTHON) -r environment.txt
	$(VENV)/bin/uv pip install --quiet --python $(PYTHON) --no-deps -e .
	touch $(STAMP)

# Execute every notebook at the course budget, in place, in reading order; figures land in figures/.
run: $(STAMP)
	@for nb in $(NOTEBOOKS); do \
	  echo "== $$nb (budget $${MINILIB_BUDGET:-course})"; \
	  $(PYTHON) -m jupyter nbconvert --to notebook --execute --inplace \
	    --ExecutePreprocessor.timeout=-1 "$$nb" || exit 1; \
	done

# The formatter and linter, the student copies and the course's two sites, two at a time, then the unit, property and
# "it learns" tests and every notebook under nbval at the quick budget, which read the student copies made here
# (TEST_STUDENT_COPIES) rather than make their own. The sites come first: built beside the tests, they slowed the tests'
# collection on both workers by more than they took alone.
test: $(STAMP)
	$(MAKE) --no-print-directory -j 2 lint student site student-site
	TEST_STUDENT_COPIES=$(abspath $(STUDENT_DIR)) $(MAKE) --no-print-directory unit-and-notebooks

# ruff (pyproject.toml): the tree as the formatter writes it, and no lint error
lint: $(STAMP)
	$(PYTHON) -m ruff format --check .
	$(PYTHON) -m ruff check .

# One OpenMP thread a process, and two processes: xdist's two workers (--dist loadgroup: the tests that read one
# executed student copy on one worker, which executes it once; a notebook's cells in order on one worker, one kernel
# each). With more OpenMP threads than free cores, a thread that waits at a barrier spins while the one it waits for
# is descheduled, and beside a second CPU-bound job every step waits; with one thread a process, a shared machine
# only shares the cores. The make commands that tests run start afresh (MAKEFLAGS empty), outside the job slots of the
# make that runs the tests.
TEST_ENV = MINILIB_BUDGET=quick OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MAKEFLAGS=

unit: $(STAMP)
	$(TEST_ENV) $(PYTHON) -m pytest -n 2 --dist loadgroup tests

notebooks: $(STAMP)
	$(TEST_ENV) $(PYTHON) -m pytest -n 2 --dist loadfile --nbval-lax --nbval-current-env $(NOTEBOOKS)

# Both in one session, as `make test` runs them: one start-up, and a worker that ends the tests early takes notebooks;
# a notebook's cells are one xdist group, in their order (tests/conftest.py).
unit-and-notebooks: $(STAMP)
	$(TEST_ENV) $(PYTHON) -m pytest -n 2 --dist loadgroup --nbval-lax --nbval-current-env tests $(NOTEBOOKS)

# The course as a static HTML site in build/site/ (open build/site/index.html): the committed, executed notebooks
# (nothing re-executed), the README as the front page, a page of the results, the engineering page (docs/engineering.md);
# any Sphinx warning is an error.
site: $(STAMP)
	$(call writable,$(BUILD_DIR))
	rm -rf $(BUILD_DIR)/site
	$(PYTHON) -m sphinx -W --keep-going -q -b html -c docs . $(BUILD_DIR)/site

# Student copies of the notebooks in build/student/, made by nbgrader's generate_assignment: each exercise's solution
# (between ### BEGIN SOLUTION and ### END SOLUTION, or a markdown cell marked as a written answer) replaced by a stub,
# every output cleared, the checks kept. They run from build/student/ as the notebooks do from notebooks/.
STUDENT_DIR ?= $(BUILD_DIR)/student
STUDENT_COURSE ?= $(BUILD_DIR)/nbgrader
student: $(STAMP)
	$(call writable,$(STUDENT_DIR))
	$(call writable,$(STUDENT_COURSE))
	rm -rf $(STUDENT_DIR) $(STUDENT_COURSE)
	mkdir -p $(STUDENT_COURSE)/source/course $(STUDENT_DIR)
	cp $(NOTEBOOKS) $(STUDENT_COURSE)/source/course/
	cd $(STUDENT_COURSE) && PATH="$(abspath $(VENV))/bin:$$PATH" nbgrader generate_assignment course \
	  --CourseDirectory.root=. --ClearSolutions.text_stub="*Your answer here: why does it come out so?*" --log-level=WARN
	cp $(STUDENT_COURSE)/release/course/*.ipynb $(STUDENT_DIR)/
	$(PYTHON) -m minilib.course $(STUDENT_DIR)

# The student's site in build/student-site/ (open build/student-site/index.html), for an instructor to publish: the
# student copies as pages (no solution, no output) under a front page of their own (docs/student/index.md, the site's
# index.html), without the results that would answer the exercises; any Sphinx warning is an error.
STUDENT_SITE_SOURCE = $(BUILD_DIR)/student-site-source
student-site: student
	$(call writable,$(BUILD_DIR))
	rm -rf $(BUILD_DIR)/student-site $(STUDENT_SITE_SOURCE)
	mkdir -p $(STUDENT_SITE_SOURCE)/notebooks $(STUDENT_SITE_SOURCE)/docs
	cp docs/student/index.md $(STUDENT_SITE_SOURCE)/
	cp docs/background.md $(STUDENT_SITE_SOURCE)/docs/
	cp $(STUDENT_DIR)/*.ipynb $(STUDENT_SITE_SOURCE)/notebooks/
	COURSE_SITE=student $(PYTHON) -m sphinx -W --keep-going -q -b html -c docs $(STUDENT_SITE_SOURCE) $(BUILD_DIR)/student-site

lab: $(STAMP)
	$(PYTHON) -m jupyter lab notebooks/

# The README's results table and data/README's provenance, written from the runs (make test fails where they are stale)
results-text: $(STAMP)
	$(PYTHON) -m minilib.experiments.results_text

benchmark: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(PYTHON) "$$b" || exit 1; done

# The long runs that the notebooks load, each grid a sweep (python -m minilib sweep; the grids are each experiment's GRIDS):
# Ray tasks of one torch thread each, as many at once as this machine has cores (ADDRESS=auto, or <head>:6379,
# runs them on a Ray cluster). A rerun skips complete runs and resumes the rest from their checkpoints.
SWEEP = $(PYTHON) -m minilib --budget course sweep
SWEEP_WHERE = $(if $(ADDRESS),--address $(ADDRESS))

# notebooks 03, 06, 09 and 10: a random agent's whole episodes on each game they compare with it (32 ALE, 64 MinAtar)
random-agent-results: $(STAMP)
	$(SWEEP) random-agent $(SWEEP_WHERE)

# notebook 02: the five rewards, with and without the TV, seeds 0-4, 65,536 steps each
noisy-tv-results: $(STAMP)
	$(SWEEP) noisy-tv $(SWEEP_WHERE)

# notebook 03: MinAtar's grid (three games x sticky on/off x disagreement/prediction error x seeds 1-5, ICM and
# dropout disagreement on sticky Breakout, prediction error on Breakout with the reset as the episode-end target),
# 300,000 agent steps each; STEPS extends every run
STEPS ?= 300000
minatar-results: $(STAMP)
	$(SWEEP) minatar $(SWEEP_WHERE) -- --steps $(STEPS)

# notebook 08's scale curve: the grid's Space Invaders and Breakout runs of both rewards, sticky on and off, made
# again from their start to SCALE_STEPS into a folder of their own (data/results/scale/), so that notebook 03's grid
# keeps its runs; notebook 08 prints what a run took on one core and the 40 runs' core-hours, and a rerun of the target
# resumes the rest from their checkpoints (data/checkpoints/scale/, on the machine that made them)
SCALE_STEPS ?= 3000000
SCALE_WHERE = --results-dir data/results/scale --checkpoints-dir data/checkpoints/scale
minatar-scale-results: $(STAMP)
	$(PYTHON) -m minilib --budget course $(SCALE_WHERE) sweep minatar-scale $(SWEEP_WHERE) -- --steps $(SCALE_STEPS)

# notebook 09, why disagreement scores lower where nothing is random: the grid's settings on the fresh seeds 21-25 of
# Space Invaders and Breakout (sticky off, then on), H1's forward models narrower and wider and prediction error with
# its pull toward the score flattened (sticky off), H2's tuning of each reward's settings on seeds 11-12 and its tuned
# arms on seeds 21-25 (minatar.TUNED_SETTINGS, the tuning's choice), into a results folder of their own
# (data/results/causes/)
CAUSES_WHERE = --results-dir data/results/causes --checkpoints-dir data/checkpoints/causes
minatar-causes-results: $(STAMP)
	for grid in minatar-causes minatar-causes-fit minatar-causes-ablation minatar-causes-tuning minatar-causes-tuned; do \
	  $(PYTHON) -m minilib --budget course $(CAUSES_WHERE) sweep $$grid $(SWEEP_WHERE) -- --steps $(STEPS) || exit 1; \
	done

# notebook 03: the ALE runs (30), 1M frames each at the course sizes; FRAMES=4000000 extends every run
FRAMES ?= 1000000
atari-results: $(STAMP)
	$(SWEEP) atari $(SWEEP_WHERE) -- --frames $(FRAMES)

# notebook 06: the paper's Enduro experiment, PPO on disagreement alone and with the differentiable term, seeds 1-2
enduro-results: $(STAMP)
	$(SWEEP) enduro $(SWEEP_WHERE) -- --frames $(FRAMES)

# notebook 06: the differentiable term in PPO on MinAtar (sticky Breakout and Space Invaders, seeds 6-10: at weight 1,
# at the tuned weight, and PPO alone)
minatar-differentiable-results: $(STAMP)
	$(SWEEP) minatar-differentiable $(SWEEP_WHERE) -- --steps $(STEPS)

# notebook 06: the term's weight tuned on seed 0 of both games (0.01, 0.1 or 1)
minatar-differentiable-tuning: $(STAMP)
	$(SWEEP) minatar-differentiable-tuning $(SWEEP_WHERE) -- --steps $(STEPS)

# notebook 04: the tuning of each tabletop method's policy steps a round (seeds 0-2 of the 2D table, 1/4/16 steps,
# 1,000 samples each), then every method at its tuned steps (tabletop.POLICY_STEPS) on the fresh seeds 3-7 of both tables
tabletop-tuning: $(STAMP)
	$(SWEEP) tabletop-tuning $(SWEEP_WHERE)

tabletop-results: $(STAMP)
	$(SWEEP) tabletop-results $(SWEEP_WHERE)

# notebook 07, is the tabletop's verdict the method or the setup: the plain REINFORCE's learning rate on seeds 0-2 of
# the 2D table (its fresh seeds are tabletop-results'); the policy steps in each new setup (random features of a noisy
# camera; 64 px x 8 orientations) on seeds 0-2, then each setup's methods at their tuned steps on the fresh seeds 3-7
tabletop-plain-tuning: $(STAMP)
	$(SWEEP) tabletop-plain-tuning $(SWEEP_WHERE)

tabletop-setups-tuning: $(STAMP)
	$(SWEEP) tabletop-setups-tuning $(SWEEP_WHERE)

tabletop-setups: $(STAMP)
	$(SWEEP) tabletop-setups $(SWEEP_WHERE)

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
