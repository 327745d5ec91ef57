"""FetchPush: Tables Ia-IIb and III, the noise-grid calibration and the training study that fixed the budgets.

``job`` (settings, demonstrations, one trained and evaluated model), ``protocol`` (the noise and
disturbance measurements), ``tables`` and ``table3`` (the tables and their stages), ``calibration``
(the noise grid, on BC alone), ``study`` and ``study_report`` (data size, action weight, updates),
``figures`` (the pictures notebooks 03-04 show).
"""
