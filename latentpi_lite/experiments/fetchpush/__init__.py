"""FetchPush: Tables Ia-IIb and III, the noise-grid calibration and the training study behind the budgets.

``settings`` (everything besides method, C, fraction and seed that changes a job, per profile),
``job`` (demonstrations, one trained and evaluated model, its record check), ``protocol`` (the
noise and disturbance measurements), ``layout`` (what Tables Ia-IIb hold: rows, columns, metric),
``tables`` and ``table3`` (the tables and their stages), ``calibration`` (the noise grid, on BC
alone), ``study_settings``, ``study`` and ``study_report`` (data size, action weight, updates),
``figures`` (the pictures notebooks 03-04 show).
"""
