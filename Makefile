# Two commands on a fresh machine with Python >= 3.10 and pip:
#   make demo   create .venv, install escort, run the flagship scenario and write its report
#   make test   create .venv with the test extras, run ruff check, ruff format --check, mypy,
#               pytest (on two workers, pytest-xdist)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: demo test reproduce clear-view bench campaign screenshot clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

$(VENV)/.base-installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e .
	touch $@

$(VENV)/.test-installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e '.[test]'
	touch $@ $(VENV)/.base-installed

demo: $(VENV)/.base-installed
	$(BIN)/escort run

# pytest on two workers (the machines have two cores), each test file on one of them so its
# module fixtures are built once: 280 s instead of 480 s of pytest here
test: $(VENV)/.test-installed
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest -n 2 --dist loadfile

# Every thesis scenario at full length; writes docs/reproduction.md from what it measures.
# Then each of them again on both paths of the control step (escort.compiled): their logs
# agree to 1e-9, so the claims are the reference path's too.
reproduce: $(VENV)/.base-installed
	$(BIN)/python -m escort.experiments.reproduce --out runs/reproduce --doc docs/reproduction.md
	$(BIN)/python -m escort.experiments.paths --tol 1e-9

# The clear-view scenes (issue 14), each with and without the line-of-sight term, and the
# viewpoint search; prints the table of docs/clear-view.md.
clear-view: $(VENV)/.base-installed
	$(BIN)/python -m escort.experiments.clear_view --out runs/clear-view

# Measures the step on the reference and the compiled path (step, stages, judge, estimator,
# growth, cold start) and writes the generated section of docs/performance.md; then the
# robot, QP and law benchmarks, whose tables the hand-written sections quote.
bench: $(VENV)/.base-installed
	$(BIN)/python benchmarks/performance_report.py --doc docs/performance.md
	$(BIN)/python benchmarks/robot_bench.py
	$(BIN)/python benchmarks/qp_bench.py
	$(BIN)/python benchmarks/law_bench.py

# The benchmark campaign of docs/safety.md: 1000 feasible scenes of 5 s, seed 3, on every
# core (hours on two cores; rerun to resume). Its page: runs/campaign-feasible-3/report.html
campaign: $(VENV)/.base-installed
	nice -n 19 $(BIN)/escort campaign run feasible --n 1000 --seed 3 --duration 5 \
		--out runs/campaign-feasible-3

# The README's picture of the flagship report (needs Debian's chromium, as the browser test);
# always redrawn from a fresh flagship run, so that it shows the report as the code draws it.
screenshot: $(VENV)/.test-installed
	$(BIN)/escort run --quiet --out runs/flagship
	$(BIN)/python -c "from escort.viz.report import screenshot_report; screenshot_report('runs/flagship/report.html', 'docs/report-screenshot.png')"

clean:
	rm -rf $(VENV) runs .pytest_cache
