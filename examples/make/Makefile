# A Make-driven study over the stlmission CLI: every stage is a file target, so
# `make` re-runs only what is older than its inputs (touch a mission: only that
# mission's chain runs again). Documented in docs/studies.md.
#
#   make -C examples/make                    # plan, report, export every mission
#   make -C examples/make check              # ... and fail if a plan misses its spec
#   make -C examples/make MISSIONS=mockup_2uav OUT=/tmp/study
#
# Exit 4 of refine, report and export (planned, but the specification is not satisfied)
# writes the artefact and is a result of the study, not a failure of the build; `check`
# turns it into one. Every other non-zero exit stops the build.

STLMISSION ?= stlmission
MISSION_DIR ?= ../../missions
MISSIONS ?= mockup_2uav mockup_2uav_preferences
OUT ?= out

accept4 = status=$$?; test $$status -eq 4 || exit $$status

reports := $(MISSIONS:%=$(OUT)/%/report.json)
exports := $(MISSIONS:%=$(OUT)/%/csv/.done)

# Every artefact is named as a target, so none is an intermediate file of the pattern
# rules: Make keeps them, and checks each one against its inputs.
chain := $(foreach m,$(MISSIONS),$(OUT)/$(m)/targets.json $(OUT)/$(m)/allocation.json \
  $(OUT)/$(m)/plan.json)

.PHONY: all check clean
.DELETE_ON_ERROR:

all: $(chain) $(reports) $(exports) $(OUT)/verdicts.txt

$(OUT)/%/targets.json: $(MISSION_DIR)/%.yaml
	@mkdir -p $(@D)
	$(STLMISSION) -q targets $< -o $@

$(OUT)/%/allocation.json: $(OUT)/%/targets.json
	$(STLMISSION) -q allocate $< -o $@

$(OUT)/%/plan.json: $(OUT)/%/allocation.json
	$(STLMISSION) -q refine $< -o $@ || { $(accept4); }

# The report, its JUnit XML (one test case per clause and check) and a JSON summary.
$(OUT)/%/report.json: $(OUT)/%/plan.json
	$(STLMISSION) -q report $< -o $@ --junit $(@D)/report.xml --json > $(@D)/summary.json \
	  || { $(accept4); }

$(OUT)/%/csv/.done: $(OUT)/%/plan.json
	$(STLMISSION) -q export $< --format csv -o $(@D) || { $(accept4); }
	@touch $@

$(OUT)/verdicts.txt: $(reports)
	@for r in $(reports); do \
	  printf '%s %s\n' "$$(basename $$(dirname $$r))" \
	    "$$(grep -o '"verdict": "[a-z]*"' $$(dirname $$r)/summary.json | cut -d'"' -f4)"; \
	done > $@
	@cat $@

check: all
	$(STLMISSION) validate $(foreach m,$(MISSIONS),$(MISSION_DIR)/$(m).yaml \
	  $(OUT)/$(m)/targets.json $(OUT)/$(m)/allocation.json $(OUT)/$(m)/plan.json \
	  $(OUT)/$(m)/report.json) --junit $(OUT)/validate.xml
	@! grep -q ' fail$$' $(OUT)/verdicts.txt || { echo "some plans miss their spec:"; \
	  grep ' fail$$' $(OUT)/verdicts.txt; exit 4; }

clean:
	rm -rf $(OUT)
