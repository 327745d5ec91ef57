"""Test setup shared by the unit tests and nbval.

Set before anything imports the package, and inherited by the nbval kernels (child processes):
quick profile, headless matplotlib, figures written to a throwaway folder so tests never touch
the committed full-profile results.
"""

import os
import tempfile

os.environ["LATENTPI_QUICK"] = "1"
os.environ.pop("LATENTPI_PROFILE", None)          # a shell's LATENTPI_PROFILE would override the quick profile
os.environ["MPLBACKEND"] = "Agg"
os.environ.setdefault("LATENTPI_FIGURES_DIR", tempfile.mkdtemp(prefix="latentpi_test_figures_"))
os.environ.setdefault("LATENTPI_RESULTS_DIR", tempfile.mkdtemp(prefix="latentpi_test_results_"))
