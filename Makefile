# The project's commands. `make run` and `make test` create .venv from environment.txt when it is missing.
VENV    := .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-from-environment-txt
NOTEBOOKS := $(sort $(wildcard notebooks/[0-9][0-9]_*.ipynb))
export MUJOCO_GL ?= egl

.PHONY: setup run test unit notebooks lab benchmark noisy-tv-results atari-results enduro-results tabletop-tuning tabletop-results clean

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

# The tabletop runs that notebook 04 loads, at the course sizes (32 px, R 8). First the tuning: on seeds 0-2 of
# the 2D table, every learning method at 1, 4 and 16 policy steps a round, 1,000 samples each (the longest first,
# so that the two processes finish together); each method's best, by its mean interaction rate, is
# tabletop.POLICY_STEPS. Then the results: both tables, every method at its tuned steps, the fresh seeds 3-7.
LEARNING_METHODS = differentiable differentiable_exact reinforce_disagreement reinforce_curiosity
TABLETOP_TUNING = $(foreach steps,16 4 1,$(foreach method,$(LEARNING_METHODS),$(foreach seed,0 1 2,$(method),$(seed),$(steps)))) \
	$(foreach seed,0 1 2,random,$(seed),1)
tabletop-tuning: $(STAMP)
	@printf '%s\n' $(TABLETOP_TUNING) | tr ',' ' ' | OMP_NUM_THREADS=1 xargs -P 2 -L 1 sh -c \
		'$(PYTHON) -m minilib --budget course tabletop --table 2d --method $$0 --seed $$1 --policy-steps $$2 --samples 1000 > /dev/null 2>&1 && echo "done 2d $$0 seed $$1, $$2 policy steps"'

TABLETOP_SAMPLES ?= 1000
TABLETOP_RESULTS = $(foreach table,3d 2d,$(foreach method,$(LEARNING_METHODS) random,$(foreach seed,3 4 5 6 7,$(table),$(method),$(seed))))
tabletop-results: $(STAMP)
	@printf '%s\n' $(TABLETOP_RESULTS) | tr ',' ' ' | OMP_NUM_THREADS=1 xargs -P 2 -L 1 sh -c \
		'$(PYTHON) -m minilib --budget course tabletop --table $$0 --method $$1 --seed $$2 --samples $(TABLETOP_SAMPLES) > /dev/null 2>&1 && echo "done $$0 $$1 seed $$2"'

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
