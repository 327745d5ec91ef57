"""FetchPush: environment, scripted expert, demonstrations and batched noisy evaluation.

========================= =================================================================
module                    holds
========================= =================================================================
:mod:`.env`               constants (``OBS_FIELDS``, ``EPISODE_STEPS``, ...), env-seed ranges,
                          ``make_env``, the lockstep :class:`FetchPushBatch`, the robot-model hash
:mod:`.expert`            :class:`ExpertSettings`, :func:`expert_actions`, :class:`ScriptedExpert`
:mod:`.evaluation`        the noise channels' scale, batch policies,
                          :func:`evaluate`, noise curves, disturbance sweeps
:mod:`.disturbances`      :class:`Disturbance` (actuation bias and drift, sensor offset), Table III's levels
:mod:`.demonstrations`    :class:`Demonstrations`: collect, save, load, hash
:mod:`.measure`           the expert's measurement, ``python -m latentpi_lite.tasks.fetchpush``
========================= =================================================================

Import the submodule, e.g. ``from latentpi_lite.tasks.fetchpush import evaluation``; this package
file imports nothing. Units: metres; actions in the env's ``[-1, 1]`` displacement units.
"""
