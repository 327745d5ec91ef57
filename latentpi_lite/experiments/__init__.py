"""The experiments: one folder per experiment, each with the same roles.

* ``fetchpush``: Tables I-III and the noise curves -- ``settings`` (profiles), ``job`` (one trained
  and evaluated model), ``protocol`` (noise and disturbances), ``tables``, ``table3``,
  ``calibration`` (the noise grid), ``figures``, and the training study (``study_settings``,
  ``study``, ``study_report``).
* ``letters``: Fig. 2 -- ``settings``, ``job``, ``training``, ``stats``, ``legibility``, ``figures``.
* ``ur5``: the UR5e writing pages (``pages``), deploying Fig. 2's models.
* ``teaching``: notebooks 01-03's figures and the notebooks' shared text.

Shared by all: ``methods`` (the method registry that builds each method's configs), ``profiles``
(quick / full / paper overrides), ``paper`` (the paper's values and claims), ``stage`` (what a
stage returns).
"""
