"""latentpi_lite: switching latent PI controllers, the paper's baselines, and its experiments.

Modules, one job each (see README): ``config`` (profiles, seeds, paths), ``provenance``
(atomic writes, what every figure carries beside it), ``control`` (linear <=> P algebra,
integrators, python-control loops), ``model`` and ``train`` (the skill model and its trainer).
"""

__version__ = "0.1.0"
