# The project's commands. `make run` and `make test` create .venv from environment.txt when it is missing.
VENV    := .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-from-environment-txt
NOTEBOOKS := $(sort $(wildcard notebooks/[0-9][0-9]_*.ipynb))
export MUJOCO_GL ?= egl

.PHONY: setup run test unit notebooks lab benchmark clean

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

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
