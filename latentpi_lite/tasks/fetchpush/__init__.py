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

Every public name is re-exported here: ``from latentpi_lite.tasks import fetchpush`` then
``fetchpush.evaluate(...)``. Units: metres; actions in the env's ``[-1, 1]`` displacement units.
"""

from latentpi_lite.core.metrics import robustness_auc  # re-exported: the canonical Table II metric
from latentpi_lite.tasks.fetchpush.env import (
    ACTION_DIM,
    DEFAULT_TEST_SEED,
    ENV_ACTION_DIM,
    ENV_ID,
    EPISODE_STEPS,
    OBS_DIM,
    OBS_FIELDS,
    ROBOT_MODEL_FILES,
    SEED_RANGES,
    SUCCESS_DISTANCE_M,
    TEST_SEEDS,
    TRAIN_SEEDS,
    VALIDATION_SEEDS,
    FetchPushBatch,
    SeedRange,
    check_seed_ranges_disjoint,
    make_env,
    N_TEST_EPISODES,
    policy_observation,
    robot_model_sha256,
    shared_batch,
)
from latentpi_lite.tasks.fetchpush.expert import ExpertSettings, ScriptedExpert, stack_settings, expert_actions
from latentpi_lite.tasks.fetchpush.disturbances import (
    DISTURBANCE_KINDS,
    DISTURBANCE_LEVELS,
    DISTURBANCE_UNITS,
    SENSOR_OFFSET_CHANNELS,
    Disturbance,
    check_disturbance_levels,
    episode_directions,
)
from latentpi_lite.tasks.fetchpush.evaluation import (
    NOISE_CHANNEL_FLOOR,
    BatchPolicy,
    EvaluationResult,
    ExpertPolicy,
    ZeroPolicy,
    check_noise_levels,
    episode_noise,
    evaluate,
    evaluate_disturbances,
    evaluate_noise_curve,
    noise_channel_scale,
)
from latentpi_lite.tasks.fetchpush.demonstrations import (
    FORMAT_VERSION,
    Demonstrations,
    collect_demonstrations,
    demonstrations_sha256,
    load_demonstrations,
    run_expert_episodes,
    save_demonstrations,
)
from latentpi_lite.tasks.fetchpush.measure import measure_expert

__all__ = [
    "ACTION_DIM", "DEFAULT_TEST_SEED", "DISTURBANCE_KINDS", "DISTURBANCE_LEVELS", "DISTURBANCE_UNITS",
    "ENV_ACTION_DIM", "ENV_ID", "EPISODE_STEPS", "FORMAT_VERSION", "NOISE_CHANNEL_FLOOR",
    "OBS_DIM", "OBS_FIELDS", "ROBOT_MODEL_FILES", "SEED_RANGES", "SENSOR_OFFSET_CHANNELS",
    "SUCCESS_DISTANCE_M", "TEST_SEEDS", "TRAIN_SEEDS", "VALIDATION_SEEDS",
    "BatchPolicy", "Demonstrations", "Disturbance", "EvaluationResult", "ExpertPolicy", "ExpertSettings",
    "FetchPushBatch", "ScriptedExpert", "SeedRange", "ZeroPolicy",
    "check_disturbance_levels", "check_seed_ranges_disjoint", "collect_demonstrations",
    "demonstrations_sha256", "episode_directions", "episode_noise", "evaluate", "evaluate_disturbances",
    "evaluate_noise_curve", "expert_actions", "load_demonstrations", "make_env", "measure_expert",
    "N_TEST_EPISODES", "noise_channel_scale", "policy_observation", "robot_model_sha256", "robustness_auc",
    "run_expert_episodes", "save_demonstrations", "shared_batch",
]
