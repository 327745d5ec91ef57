# Two commands do everything on a fresh clone:
#   make reproduce   the project's main job (quick profile unless PROFILE=full)
#   make test        unit tests + every notebook through nbval, in quick mode
# Both build .venv from environment.txt first (once; again only when the lock changes).

PY := .venv/bin/python
PROFILE ?= quick

.PHONY: venv reproduce test clean

venv: .venv/.installed

.venv/.installed: environment.txt pyproject.toml scripts/bootstrap_venv.sh
	scripts/bootstrap_venv.sh

reproduce: venv
	$(PY) -m latentpi_lite reproduce --profile $(PROFILE)

test: venv
	LATENTPI_QUICK=1 MPLBACKEND=Agg $(PY) -m pytest

clean:
	rm -rf .venv results figures/quick
