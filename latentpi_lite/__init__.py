"""latentpi_lite: switching latent PI controllers, the paper's baselines, and its experiments.

A foundation and five layers, each a subpackage; a layer imports only the foundation and the
layers before it in this list (core < tasks < runner < experiments < pipeline; the runner imports
the foundation only):

* foundation (top-level modules): ``config`` (profiles, folders, seeds), ``validate`` (checks of the
  values that enter), ``provenance`` (atomic files and their provenance).
* ``core``: the skill model and its heads, the trainer, control algebra and the integrator,
  metrics and statistics, result schemas.
* ``tasks``: FetchPush, the letters (Character Trajectories), the UR5e arm, notebook 02's point mass.
* ``runner``: jobs and their keys, the results cache, claims, backends, code versions (task-agnostic).
* ``experiments``: one folder per experiment (``fetchpush``, ``letters``, ``ur5``, ``teaching``), each
  with the same roles (settings, job, tables or figures, stages), and the shared method registry,
  profiles, paper values and stage output.
* ``pipeline``: ``reproduce``, the report and its verdicts.

``data/`` holds the package data (the paper's tables and claims, the labelled letter data,
calibration results, code versions).
"""

__version__ = "0.1.0"
