# batbot: every target installs what it needs into .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-dev

.PHONY: test lint bench reproduce reproduce-baseline install clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# (nothing is compiled: a change of the dependencies reinstalls)
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $@

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/batbot bench --out benchmarks/results.json

# The whole reproduction on one machine: the paired sweep (three trajectory generators x both estimators on 1000
# throws), the paper's printed c_v as its own condition (300 throws), the restitution sensitivity (300 throws x 0.4,
# 0.8), bat speed against torque (3-8 m/s x the generators, 40 throws), the breaking-ball study (the planner modes x
# the generators x both estimators on 1000 breaking balls; the start policies, the re-plan period and the Kalman's
# model mismatch on the same balls), the timing tolerance on trials (100 of the paper's throws, every estimate's time
# off by -50 to +100 ms, both estimators), a few fully logged trials for the paper's
# figures, the estimator evaluation, the section-4 analyses, the report in reports/paper-reproduction/, and the
# sensor-fault study in reports/paper-reproduction/faults/. Rows computed by other code are recomputed.
REPRO_RUN := runs/paper-reproduction
REPRO_OUT := reports/paper-reproduction
reproduce: $(STAMP)
	@date +%s > .reproduce-started
	@# The nine sweeps on one local cluster (its workers start and load the code once); the later ones take their
	@# throws from the first sweep of the same throw config and seed (paper, breaking: throw i does not depend on how
	@# many are drawn).
	$(BIN)/batbot sweep paper paper-printed restitution pareto breaking breaking-policy replan mismatch timing \
		--out $(REPRO_RUN) --out $(REPRO_RUN)-printed --out $(REPRO_RUN)-restitution --out $(REPRO_RUN)-pareto \
		--out $(REPRO_RUN)-breaking --out $(REPRO_RUN)-policy --out $(REPRO_RUN)-replan --out $(REPRO_RUN)-mismatch \
		--out $(REPRO_RUN)-timing --recompute-stale
	@# The figures' trials and the estimator evaluation (one process each) beside the analyses (one per core, whose
	@# tail leaves a core idle); their output is printed when all three are done.
	$(BIN)/batbot simulate --n 6 --seed 2006 --log all --render --out $(REPRO_RUN)/figures \
		> $(REPRO_RUN)/simulate.log 2>&1 & sim=$$!; \
	$(BIN)/batbot estimate --n 100 --seed 2006 --out $(REPRO_RUN)/estimate > $(REPRO_RUN)/estimate.log 2>&1 & est=$$!; \
	$(BIN)/batbot analyze --out $(REPRO_RUN)/analyses; an=$$?; \
	wait $$sim; s=$$?; wait $$est; e=$$?; cat $(REPRO_RUN)/simulate.log $(REPRO_RUN)/estimate.log; \
	test $$an -eq 0 && test $$s -eq 0 && test $$e -eq 0
	@# The main report (one process) beside the sensor-fault sweep; the faults report, which goes into the main
	@# report's folder, after both.
	$(BIN)/batbot report $(REPRO_RUN) $(REPRO_RUN)-printed $(REPRO_RUN)-restitution $(REPRO_RUN)-pareto \
		$(REPRO_RUN)-breaking $(REPRO_RUN)-policy $(REPRO_RUN)-replan $(REPRO_RUN)-mismatch $(REPRO_RUN)-timing \
		--figures-from $(REPRO_RUN)/figures --include $(REPRO_RUN)/estimate --include $(REPRO_RUN)/analyses \
		--out $(REPRO_OUT) > $(REPRO_RUN)/report.log 2>&1 & rep=$$!; \
	$(BIN)/batbot sweep faults --out $(REPRO_RUN)-faults --recompute-stale; sw=$$?; \
	wait $$rep; r=$$?; cat $(REPRO_RUN)/report.log; test $$sw -eq 0 && test $$r -eq 0
	$(BIN)/batbot report $(REPRO_RUN)-faults --out $(REPRO_OUT)/faults
	$(BIN)/python -m batbot.bench.reproduce_time $$(cat .reproduce-started) benchmarks/reproduce.json

# The same reproduction by older code, for the speed-up: BASELINE (a commit, by default the last one before the
# compiled kernels) is cloned into a temporary folder, installed there, and its `make reproduce` timed from its first
# step into benchmarks/reproduce_baseline.json, which `make bench` sets beside benchmarks/reproduce.json. Run both on
# the same machine in the same session (each takes the machine's two cores; about 50 and 25 min here).
BASELINE ?= 6547a2f
reproduce-baseline: $(STAMP)
	$(BIN)/python -m batbot.bench.reproduce_baseline $(BASELINE) benchmarks/reproduce_baseline.json

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache .ruff_cache .hypothesis
