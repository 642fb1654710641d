# The project's commands. `make run` and `make test` create .venv from environment.txt when it is missing.
VENV    := .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-from-environment-txt
NOTEBOOKS := $(sort $(wildcard notebooks/[0-9][0-9]_*.ipynb))
export MUJOCO_GL ?= egl

.PHONY: setup run test unit notebooks lab benchmark noisy-tv-results atari-results enduro-results tabletop-results clean

setup: $(STAMP)

$(STAMP): environment.txt pyproject.toml
	test -x $(PYTHON) || python3 -m venv $(VENV)
	$(PYTHON) -m pip install --quiet -r environment.txt
	$(PYTHON) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# Execute every notebook at the course budget, in place, in reading order; figures land in figures/.
run: $(STAMP)
	@for nb in $(NOTEBOOKS); do \
	  echo "== $$nb (budget $${MINILIB_BUDGET:-course})"; \
	  $(PYTHON) -m jupyter nbconvert --to notebook --execute --inplace \
	    --ExecutePreprocessor.timeout=-1 "$$nb" || exit 1; \
	done

# Unit, property and "it learns" tests, then every notebook under nbval at the quick budget.
test: unit notebooks

unit: $(STAMP)
	MINILIB_BUDGET=quick $(PYTHON) -m pytest -n 2 tests

notebooks: $(STAMP)
	MINILIB_BUDGET=quick $(PYTHON) -m pytest --nbval-lax --nbval-current-env $(NOTEBOOKS)

lab: $(STAMP)
	$(PYTHON) -m jupyter lab notebooks/

benchmark: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(PYTHON) "$$b" || exit 1; done

# The noisy-TV runs that notebook 02 loads: the five rewards, with and without the TV, seeds 0-4, at the course
# budget (65,536 steps, about a minute each on one thread), two at a time.
REWARDS_ALL = disagreement prediction_error icm pred_error_variance dropout_disagreement
NOISY_TV_RUNS = $(foreach reward,$(REWARDS_ALL),$(foreach tv,--tv --no-tv,$(foreach seed,0 1 2 3 4,$(reward),$(tv),$(seed))))
noisy-tv-results: $(STAMP)
	@printf '%s\n' $(NOISY_TV_RUNS) | tr ',' ' ' | OMP_NUM_THREADS=1 xargs -P 2 -L 1 sh -c \
		'$(PYTHON) -m minilib --budget course noisy_tv --reward $$0 $$1 --seed $$2 > /dev/null 2>&1 && echo "done $$0 $$1 seed $$2"'

# The Atari runs that notebook 03 loads: 1M frames each at the course sizes, two at a time on one thread each
# (about 16 minutes a pair on 2 cores). Run again to resume; FRAMES=4000000 extends every run.
FRAMES ?= 1000000
ATARI_RUNS = Breakout,disagreement,--sticky,0 Breakout,prediction_error,--sticky,0 \
	Breakout,disagreement,--no-sticky,0 Breakout,prediction_error,--no-sticky,0 \
	Pong,disagreement,--sticky,0 Pong,prediction_error,--sticky,0 Pong,disagreement,--no-sticky,0 \
	Pong,prediction_error,--no-sticky,0 Breakout,icm,--sticky,0 Breakout,dropout_disagreement,--sticky,0 \
	Breakout,disagreement,--sticky,1 Breakout,prediction_error,--sticky,1
atari-results: $(STAMP)
	@printf '%s\n' $(ATARI_RUNS) | tr ',' ' ' | OMP_NUM_THREADS=1 xargs -P 2 -L 1 sh -c \
		'$(PYTHON) -m minilib --budget course atari --game $$0 --reward $$1 $$2 --seed $$3 --frames $(FRAMES) > /dev/null 2>&1 && echo "done $$0 $$1 $$2 seed $$3"'

# The paper's Enduro experiment (section 5.3 A, for notebook 04): PPO on disagreement, alone and with the
# differentiable disagreement term, sticky actions, the same sizes and length as atari-results.
enduro-results: $(STAMP)
	@printf '%s\n' 0 1 | OMP_NUM_THREADS=1 xargs -P 2 -L 1 sh -c \
		'$(PYTHON) -m minilib --budget course atari --game Enduro --reward disagreement --sticky --seed 0 --differentiable-coef $$0 --frames $(FRAMES) > /dev/null 2>&1 && echo "done Enduro differentiable-coef $$0"'

# The tabletop runs that notebook 04 loads, 2,000 samples each at the course sizes (32 px, R 8), three seeds
# each: the 3D table's three methods (about 7 minutes a differentiable run on one thread); on the 2D table
# the two other estimators, and REINFORCE curiosity reusing each round's samples for 4 and 16 policy steps
# beside the three methods with their own steps (4 for the differentiable policy, 1 for REINFORCE).
TABLETOP_RUNS = $(foreach seed,0 1 2,3d,differentiable,$(seed),4 3d,reinforce_curiosity,$(seed),1 3d,random,$(seed),1 \
	2d,differentiable_straight_through,$(seed),4 2d,reinforce_disagreement,$(seed),1 \
	2d,reinforce_curiosity,$(seed),4 2d,reinforce_curiosity,$(seed),16) \
	$(foreach seed,0 1 2,2d,differentiable,$(seed),4 2d,reinforce_curiosity,$(seed),1 2d,random,$(seed),1)
tabletop-results: $(STAMP)
	@printf '%s\n' $(TABLETOP_RUNS) | tr ',' ' ' | OMP_NUM_THREADS=1 xargs -P 2 -L 1 sh -c \
		'$(PYTHON) -m minilib --budget course tabletop --table $$0 --method $$1 --seed $$2 --policy-steps $$3 --samples 2000 > /dev/null 2>&1 && echo "done $$0 $$1 seed $$2, $$3 policy steps"'

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
