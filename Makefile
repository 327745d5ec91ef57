# Two commands do everything on a fresh clone:
#   make reproduce   the project's main job (quick profile unless PROFILE=full)
#   make test        unit tests + every notebook through nbval, in quick mode
# Both build .venv from environment.txt first (once; again only when the lock changes).
# `make test` also makes sure headless Chromium is there (scripts/ensure_chromium.sh).
# `make lab` opens the notebooks in Jupyter, quick profile unless PROFILE=full.

PY := .venv/bin/python
PROFILE ?= quick
QUICK_FLAG := $(if $(filter full,$(PROFILE)),0,$(if $(filter quick,$(PROFILE)),1,$(error PROFILE must be quick or full, got '$(PROFILE)')))

.PHONY: venv browser reproduce test lab clean

venv: .venv/.installed

.venv/.installed: environment.txt pyproject.toml scripts/bootstrap_venv.sh
	scripts/bootstrap_venv.sh

browser:
	scripts/ensure_chromium.sh

reproduce: venv
	$(PY) -m latentpi_lite reproduce --profile $(PROFILE)

test: venv browser
	LATENTPI_QUICK=1 MPLBACKEND=Agg $(PY) -m pytest

# Notebooks write figures/quick/ (quick) or figures/full/ (full), never the committed figures/.
lab: venv
	LATENTPI_QUICK=$(QUICK_FLAG) .venv/bin/jupyter lab notebooks/

clean:
	rm -rf .venv results figures/quick figures/full
