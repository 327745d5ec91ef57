# Two commands do everything on a fresh clone:
#   make reproduce   the project's main job (quick profile unless PROFILE=full or PROFILE=paper)
#   make test        unit tests + every notebook through nbval, in quick mode
# Both build .venv from environment.txt first (once; again only when the lock changes).
# `make test` also makes sure headless Chromium is there (scripts/ensure_chromium.sh).
# `make lab` opens the notebooks in Jupyter, quick profile unless PROFILE=full or PROFILE=paper.

PY := .venv/bin/python
PROFILE ?= quick
ifeq ($(filter $(PROFILE),quick full paper),)
$(error PROFILE must be quick, full or paper, got '$(PROFILE)')
endif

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
	LATENTPI_PROFILE=$(PROFILE) .venv/bin/jupyter lab notebooks/

clean:
	rm -rf .venv results figures/quick figures/full
