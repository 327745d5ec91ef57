"""latentpi_lite: switching latent PI controllers, the paper's baselines, and its experiments.

Four layers, each a subpackage; a layer imports only from the layers above it in this list:

* ``core``: the skill model and its heads, the trainer, control algebra and the integrator,
  metrics and statistics, result schemas.
* ``tasks``: FetchPush, the letters (Character Trajectories), the UR5e arm, notebook 02's point mass.
* ``experiments``: one module per table or figure set (jobs, aggregation, writers).
* ``pipeline``: profiles and paths, provenance, the sweep runner and its cache, ``reproduce``,
  the report, the paper's reference values.

``data/`` holds the package data (the paper's tables and claims, the labelled letter data).
"""

__version__ = "0.1.0"
