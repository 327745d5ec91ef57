"""FetchPush: environment factory, scripted expert, demonstrations and batched noisy evaluation.

The task is gymnasium-robotics' ``FetchPush-v4`` (MuJoCo, ``n_substeps = 20``, 50-step episodes,
success when the block's centre is within 5 cm of the goal). The gripper is blocked: a policy
outputs end-effector displacements ``(dx, dy, dz)`` in the env's ``[-1, 1]`` units
(1 = 5 cm of mocap displacement per step); the env's fourth (gripper) channel is always sent as 0.

Policy observation (``OBS_DIM = 28``, metres unless said otherwise): the env's ``observation``
(25 numbers, layout in :data:`OBS_FIELDS`) followed by ``desired_goal`` (3)::

    0:3 grip_pos   3:6 object_pos   6:9 object_rel_pos   9:11 gripper_state   11:14 object_rot (rad)
    14:17 object_velp   17:20 object_velr   20:23 grip_velp   23:25 gripper_vel   25:28 desired_goal

(velocities are per env step, i.e. already multiplied by the 0.04 s step.)

Demonstrations. The paper's were never published, so :class:`ScriptedExpert` makes them: lift,
move behind the block on the block-goal line, descend, push; each episode draws its own gains and
offsets (:class:`ExpertSettings`) so the data is varied. :func:`collect_demonstrations` keeps only
successful episodes and is deterministic given its seed; :func:`save_demonstrations` /
:func:`load_demonstrations` write and validate a versioned ``.npz``. Train, validation and test
episodes use disjoint env-seed ranges (:data:`TRAIN_SEEDS`, :data:`VALIDATION_SEEDS`,
:data:`TEST_SEEDS`).

Measured here (``python -m latentpi_lite.tasks.fetchpush``, CPU, mujoco 3.11, gymnasium-robotics 1.4.2):
on 200 fresh seeds (TEST_SEEDS.start ...) the randomised expert, as used for collection, succeeds
on 197 / 200 (98.5 %); the nominal expert run through :func:`evaluate` from the 28-D vector on
200 / 200 (100.0 %). The expert was tuned on train seeds only.

Evaluation (:func:`evaluate`) rolls ``B`` environments in lockstep, one batched policy call per
step, episode ``k`` on env seed ``seed + k``. Observation noise for robustness is zero-mean
Gaussian, added to the 28-D vector the policy sees and never to the simulator; it is drawn per
episode from ``(seed + k, noise stream)`` so it does not depend on the batch size, and the same
standard-normal draws are scaled for every noise level (common random numbers make the curve
smooth). :data:`NOISE_LEVELS` and how it was chosen are documented there.

Speed: through gym's wrappers, ``env.step`` spends ~45 % of its time outside MuJoCo (wrappers,
name look-ups, list loops in ``_set_action``, dict copies in ``_get_obs``). :class:`FetchPushBatch`
does the same to the simulator with cached ids and addresses, and reads the 28-D observation
straight from ``mjData`` into one preallocated ``(B, 28)`` array; ``tests/test_fetchpush.py``
checks it reproduces ``env.step``'s observations. ``benchmarks/bench_fetchpush_eval.py`` (CPU
time, shared 2-core machine, best of 3): raw ``mj_step`` 874 env-steps/s, ``env.step`` 483 (0.55
of raw), :func:`evaluate` 733-748 (0.84-0.86 of raw).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import io
import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from latentpi_lite.pipeline import config
from latentpi_lite.core.metrics import robustness_auc  # re-exported: the canonical Table II metric
from latentpi_lite.pipeline.provenance import atomic_write_bytes, package_versions

ENV_ID = "FetchPush-v4"
EPISODE_STEPS = 50            # FetchPush-v4's TimeLimit; success is read at the last of them
OBS_DIM = 28                  # observation (25) + desired_goal (3)
ACTION_DIM = 3                # (dx, dy, dz); the gripper channel is sent as 0
ENV_ACTION_DIM = 4
SUCCESS_DISTANCE_M = 0.05     # the env's distance_threshold (checked against the env at make time)

#: Where each named quantity sits in the 28-D policy observation.
OBS_FIELDS: dict[str, slice] = {
    "grip_pos": slice(0, 3),
    "object_pos": slice(3, 6),
    "object_rel_pos": slice(6, 9),
    "gripper_state": slice(9, 11),
    "object_rot": slice(11, 14),
    "object_velp": slice(14, 17),
    "object_velr": slice(17, 20),
    "grip_velp": slice(20, 23),
    "gripper_vel": slice(23, 25),
    "desired_goal": slice(25, 28),
}

#: Observation-noise grid of the robustness tables (std of the Gaussian added to all 28 numbers the
#: policy sees, raw observation units: metres, metres per step, radians), the same for every method.
#: Chosen on the trained BC of the full profile's settings (400 demos, 60 epochs; 100 test episodes
#: from TEST_SEEDS.start): 0 -> 37 %, 0.5 mm -> 14 %, 1 mm -> 11 %, 2 mm -> 6 % (the zero policy's
#: floor is 4-6 %: blocks that start within 5 cm of the goal), so the grid spans BC's fall from its
#: clean success to near zero. Learnt policies are far more sensitive than the scripted expert
#: (0.0025 -> 100 %, 0.005 -> 82 %, 0.01 -> 8 %; ``python -m latentpi_lite.tasks.fetchpush``) because
#: they normalise every input by its training std, and a few inputs are nearly constant (goal
#: height: std 0.15 mm, block height: 0.45 mm, finger velocities ~1 mm): 1 mm of noise is several
#: of their stds. Flooring the normaliser's std at 1 cm was tried: it bought little robustness
#: (BC 7 % instead of 6 % at 2 mm) and cost clean success (BC 27 % instead of 37 %, MDN 20 % instead
#: of 50 %), so the models keep the plain normaliser. Four levels, because each costs ~6.5 s of
#: evaluation per trained model and the full sweep has 125 of them.
NOISE_LEVELS: tuple[float, ...] = (0.0, 0.0005, 0.001, 0.002)

_NOISE_STREAM = 0x0B5E           # second word of the per-episode noise seed: (env seed, stream)
_EXPERT_STREAM = 0xE4E7          # ... and of the per-episode expert-settings seed
FORMAT_VERSION = 1               # of the demonstration .npz; bump when its fields change


# --------------------------------------------------------------------------------------------
# Seed ranges
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SeedRange:
    """A half-open range ``[start, stop)`` of env seeds reserved for one use."""

    name: str
    start: int
    stop: int

    def __contains__(self, seed: int) -> bool:
        return self.start <= seed < self.stop

    def check(self, first_seed: int, n_seeds: int) -> None:
        """Raise ValueError unless ``first_seed .. first_seed + n_seeds - 1`` lie in this range."""
        if not (self.start <= first_seed and first_seed + n_seeds <= self.stop):
            raise ValueError(
                f"seeds {first_seed}..{first_seed + n_seeds - 1} leave the {self.name} range "
                f"[{self.start}, {self.stop})"
            )

    def overlaps(self, other: "SeedRange") -> bool:
        return self.start < other.stop and other.start < self.stop


TRAIN_SEEDS = SeedRange("train", 0, 1_000_000)
VALIDATION_SEEDS = SeedRange("validation", 1_000_000, 1_100_000)
TEST_SEEDS = SeedRange("test", 2_000_000, 2_100_000)
SEED_RANGES = (TRAIN_SEEDS, VALIDATION_SEEDS, TEST_SEEDS)
DEFAULT_TEST_SEED = TEST_SEEDS.start    # every method is evaluated on the same episodes


def check_seed_ranges_disjoint(ranges: tuple[SeedRange, ...] = SEED_RANGES) -> None:
    """Raise ValueError if any two seed ranges overlap."""
    for i, first in enumerate(ranges):
        for second in ranges[i + 1:]:
            if first.overlaps(second):
                raise ValueError(f"seed ranges overlap: {first} and {second}")


check_seed_ranges_disjoint()


def n_test_episodes() -> int:
    """Test episodes per trained model: 100 (full profile; the paper's granularity), 10 (quick)."""
    return config.pick(quick=10, full=100)


def _check_seed(seed, what: str = "seed") -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{what} must be a non-negative int, got {seed!r}")
    return int(seed)


def _check_count(n, what: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{what} must be an int >= 1, got {n!r}")
    return int(n)


# --------------------------------------------------------------------------------------------
# Environment
# --------------------------------------------------------------------------------------------

def make_env(**kwargs):
    """``gym.make("FetchPush-v4", **kwargs)`` after registering gymnasium-robotics (~0.2-1 s)."""
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make(ENV_ID, **kwargs)


def policy_observation(obs_dict: dict) -> np.ndarray:
    """The 28-D policy vector from the env's observation dict (one env or batched: ``(..., 28)``)."""
    try:
        observation = np.asarray(obs_dict["observation"], dtype=np.float64)
        desired_goal = np.asarray(obs_dict["desired_goal"], dtype=np.float64)
    except (KeyError, TypeError) as error:
        raise ValueError(f"expected a FetchPush observation dict, got {obs_dict!r}") from error
    if observation.shape[-1:] != (25,) or desired_goal.shape[-1:] != (3,):
        raise ValueError(
            f"observation {observation.shape} / desired_goal {desired_goal.shape}: expected (..., 25) / (..., 3)"
        )
    return np.concatenate([observation, desired_goal], axis=-1)


class _FastStepper:
    """One unwrapped FetchPush env stepped without gym's wrappers or ``_get_obs``'s dict copies.

    ``step`` does to the simulator exactly what ``MujocoFetchEnv.step`` does (clip, ``_set_action``'s
    mocap update, ``mj_step(n_substeps)``, the step callback's finger pinning and ``mj_forward``) and :meth:`read_observation` computes the same
    numbers as ``_get_obs`` (same MuJoCo Jacobian calls, same Euler conversion) with cached ids.
    """

    def __init__(self, env):
        import mujoco

        self.env = env
        self.unwrapped = env.unwrapped
        model = self.unwrapped.model
        self.model, self.data, self._mujoco = model, self.unwrapped.data, mujoco
        self.n_substeps = int(self.unwrapped.n_substeps)
        self._dt = self.n_substeps * model.opt.timestep
        site = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)  # noqa: E731
        self._grip_site, self._object_site = site("robot0:grip"), site("object0")
        robot_joints = [n for n in self.unwrapped._model_names.joint_names if n.startswith("robot")]
        finger_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot_joints[-2:]]
        self._finger_qpos = np.array([model.jnt_qposadr[j] for j in finger_ids])
        self._finger_qvel = np.array([model.jnt_dofadr[j] for j in finger_ids])
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._env_action = np.zeros(ENV_ACTION_DIM)
        self._low = self.unwrapped.action_space.low
        self._high = self.unwrapped.action_space.high
        # _set_action's effect, cached: FetchPush has no actuators (nu = 0) and one mocap welded
        # to the gripper; each step the mocap is put on the welded body and moved by 5 cm x action
        welds = [i for i in range(model.neq) if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD]
        if model.nu != 0 or model.nmocap != 1 or len(welds) != 1:
            raise ValueError(f"{ENV_ID}: expected nu=0, one mocap weld; got nu={model.nu}, "
                             f"nmocap={model.nmocap}, welds={welds}")
        body_a, body_b = model.eq_obj1id[welds[0]], model.eq_obj2id[welds[0]]
        if model.body_mocapid[body_a] != -1:
            self._mocap_id, self._welded_body = model.body_mocapid[body_a], body_b
        else:
            self._mocap_id, self._welded_body = model.body_mocapid[body_b], body_a
        self._quat_delta = np.array([1.0, 0.0, 1.0, 0.0])   # the env's fixed "rotation" action

    def reset(self, seed: int) -> None:
        # Through the wrappers, so TimeLimit/OrderEnforcing stay consistent if the env is reused.
        self.env.reset(seed=int(seed))

    def step(self, action_xyz: np.ndarray) -> None:
        self._env_action[:3] = action_xyz
        action = np.clip(self._env_action, self._low, self._high)
        data = self.data
        data.mocap_pos[self._mocap_id] = data.xpos[self._welded_body] + action[:3] * 0.05
        data.mocap_quat[self._mocap_id] = data.xquat[self._welded_body] + self._quat_delta
        self._mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
        # the env's _step_callback (pin the blocked fingers at 0), with cached joint addresses
        self.data.qpos[self._finger_qpos] = 0.0
        self._mujoco.mj_forward(self.model, self.data)

    def read_observation(self, out: np.ndarray, object_xmat: np.ndarray) -> None:
        """Write the 28-D observation into ``out`` except ``object_rot`` (its matrix goes to
        ``object_xmat (3, 3)``; :class:`FetchPushBatch` converts all envs' matrices at once)."""
        mujoco, model, data = self._mujoco, self.model, self.data
        qvel = data.qvel
        grip_pos = data.site_xpos[self._grip_site]
        object_pos = data.site_xpos[self._object_site]
        mujoco.mj_jacSite(model, data, self._jacp, None, self._grip_site)
        grip_velp = (self._jacp @ qvel) * self._dt
        mujoco.mj_jacSite(model, data, self._jacp, self._jacr, self._object_site)
        object_velp = (self._jacp @ qvel) * self._dt
        object_velr = (self._jacr @ qvel) * self._dt
        out[0:3] = grip_pos
        out[3:6] = object_pos
        out[6:9] = object_pos - grip_pos
        out[9:11] = data.qpos[self._finger_qpos]
        out[14:17] = object_velp - grip_velp
        out[17:20] = object_velr
        out[20:23] = grip_velp
        out[23:25] = qvel[self._finger_qvel] * self._dt
        out[25:28] = self.unwrapped.goal
        object_xmat[:] = data.site_xmat[self._object_site].reshape(3, 3)


class FetchPushBatch:
    """``n_envs`` FetchPush envs stepped in lockstep; observations as one ``(B, 28)`` array.

    ========================= ============== ==============================================
    method                    shapes         meaning
    ========================= ============== ==============================================
    ``reset(seeds)``          ``(B,)`` ints  reset env ``b`` with ``seeds[b]`` (B <= n_envs)
    ``step(actions)``         ``(B, 3)``     one env step each, actions in [-1, 1] units
    ``observation``           ``(B, 28)``    the current policy observations (a view)
    ``success()``             ``(B,)`` bool  block within 5 cm of the goal now
    ``sim_state()``           ``(B, nq+nv)`` qpos and qvel (for checks)
    ========================= ============== ==============================================
    """

    def __init__(self, n_envs: int):
        from gymnasium_robotics.utils import rotations

        n_envs = _check_count(n_envs, "n_envs")
        self._mat2euler = rotations.mat2euler
        self.steppers = [_FastStepper(make_env()) for _ in range(n_envs)]
        threshold = self.steppers[0].unwrapped.distance_threshold
        if not np.isclose(threshold, SUCCESS_DISTANCE_M):
            raise ValueError(f"{ENV_ID} distance_threshold {threshold} != {SUCCESS_DISTANCE_M}")
        self.n_envs = n_envs
        self.active = 0
        self._observation = np.zeros((n_envs, OBS_DIM))
        self._object_xmat = np.zeros((n_envs, 3, 3))

    @property
    def observation(self) -> np.ndarray:
        return self._observation[: self.active]

    def _read(self) -> np.ndarray:
        for b in range(self.active):
            self.steppers[b].read_observation(self._observation[b], self._object_xmat[b])
        self._observation[: self.active, 11:14] = self._mat2euler(self._object_xmat[: self.active])
        return self.observation

    def reset(self, seeds) -> np.ndarray:
        seeds = np.asarray(seeds)
        if seeds.ndim != 1 or not 1 <= len(seeds) <= self.n_envs:
            raise ValueError(f"seeds must have shape (B,) with 1 <= B <= {self.n_envs}, got {seeds.shape}")
        self.active = len(seeds)
        for stepper, seed in zip(self.steppers, seeds):
            stepper.reset(_check_seed(int(seed)))
        return self._read()

    def step(self, actions: np.ndarray) -> np.ndarray:
        if actions.shape != (self.active, ACTION_DIM):
            raise ValueError(f"actions must have shape ({self.active}, {ACTION_DIM}), got {actions.shape}")
        for b in range(self.active):
            self.steppers[b].step(actions[b])
        return self._read()

    def success(self) -> np.ndarray:
        """Same test as the env's ``is_success``: ||achieved_goal - desired_goal|| < threshold."""
        obs = self.observation
        distance = np.linalg.norm(obs[:, OBS_FIELDS["object_pos"]] - obs[:, OBS_FIELDS["desired_goal"]], axis=-1)
        return distance < SUCCESS_DISTANCE_M

    def goal_distance(self) -> np.ndarray:
        obs = self.observation
        return np.linalg.norm(obs[:, OBS_FIELDS["object_pos"]] - obs[:, OBS_FIELDS["desired_goal"]], axis=-1)

    def sim_state(self) -> np.ndarray:
        return np.stack([np.concatenate([s.data.qpos, s.data.qvel]) for s in self.steppers[: self.active]])

    def close(self) -> None:
        for stepper in self.steppers:
            stepper.env.close()


_SHARED_BATCHES: dict[int, FetchPushBatch] = {}


def shared_batch(n_envs: int) -> FetchPushBatch:
    """A process-wide :class:`FetchPushBatch` of ``n_envs`` envs, made once (making envs is slow)."""
    n_envs = _check_count(n_envs, "n_envs")
    if n_envs not in _SHARED_BATCHES:
        _SHARED_BATCHES[n_envs] = FetchPushBatch(n_envs)
    return _SHARED_BATCHES[n_envs]


# --------------------------------------------------------------------------------------------
# Scripted expert
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ExpertSettings:
    """The scripted expert's knobs (metres; gains in action units per metre of error).

    The defaults are the nominal expert; :meth:`sample` draws one episode's varied settings.
    """

    gain: float = 15.0               # P gain: action = gain * (target - grip_pos), then clipped
    approach_offset: float = 0.07    # how far behind the block centre the gripper descends
    lift_height: float = 0.06        # travel height above the block centre
    push_height: float = -0.005      # gripper height relative to the block centre while pushing
    lateral_tolerance: float = 0.02  # |offset from the block-goal line| still counted as aligned
    push_lead: float = 0.04          # the push target runs this far ahead of the contact point
    steering: float = 1.5            # extra pull back onto the block-goal line, x the lateral offset
    max_push_speed: float = 0.6      # cap on the action norm while in contact with the block

    #: (low, high) of the uniform draw for each setting in :meth:`sample`.
    RANGES = {
        "gain": (10.0, 20.0),
        "approach_offset": (0.06, 0.08),
        "lift_height": (0.05, 0.08),
        "push_height": (-0.01, 0.0),
        "lateral_tolerance": (0.015, 0.025),
        "push_lead": (0.03, 0.05),
        "steering": (1.0, 2.0),
        "max_push_speed": (0.4, 0.8),
    }

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "ExpertSettings":
        return cls(**{name: float(rng.uniform(*cls.RANGES[name])) for name in cls.names()})

    @classmethod
    def for_episode(cls, env_seed: int) -> "ExpertSettings":
        """The varied settings of the demonstration on env seed ``env_seed`` (deterministic)."""
        return cls.sample(np.random.default_rng([_check_seed(env_seed, "env_seed"), _EXPERT_STREAM]))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, name) for name in self.names()])


def _stack_settings(settings: list[ExpertSettings]) -> dict[str, np.ndarray]:
    return {name: np.array([getattr(s, name) for s in settings]) for name in ExpertSettings.names()}


_CONTACT_OFFSET_M = 0.04   # grip site to block centre when the fingers touch the block's face
_HOLD_RADIUS_M = 0.015     # the expert stops once the block is this close to the goal
_NO_REAPPROACH_RADIUS_M = 0.03   # ... and does not re-approach once the block is this close


def expert_actions(grip_pos: np.ndarray, object_pos: np.ndarray, goal: np.ndarray,
                   settings: dict[str, np.ndarray]) -> np.ndarray:
    """The scripted expert's actions for a batch, from positions only (a pure state feedback).

    ============ =========== ========================================================
    argument     shape       meaning
    ============ =========== ========================================================
    grip_pos     ``(B, 3)``  gripper (grip site) position, m
    object_pos   ``(B, 3)``  block centre, m
    goal         ``(B, 3)``  desired block position, m
    settings     ``(B,)``    one array per :class:`ExpertSettings` field
    returns      ``(B, 3)``  actions in [-1, 1] units
    ============ =========== ========================================================

    Phases, decided afresh each step from geometry (so the expert recovers if the block slips):
    *push* when the gripper is low, behind the block and within ``lateral_tolerance`` of the
    block-goal line (target: ``push_lead`` ahead of the contact point, steered back onto the
    line); otherwise *lift* when low near the block, *travel* at ``lift_height`` to the approach
    point ``approach_offset`` behind the block, and *descend* there. It holds still once the block
    is within 1.5 cm of the goal (3 cm unless it is mid-push). Being a thresholded state feedback,
    it is sensitive to observation noise (see :data:`NOISE_LEVELS`).
    """
    gain = settings["gain"][:, None]
    to_goal = goal[:, :2] - object_pos[:, :2]                              # (B, 2)
    goal_distance = np.linalg.norm(to_goal, axis=-1, keepdims=True)
    direction = to_goal / np.maximum(goal_distance, 1e-6)                  # unit push direction
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=-1)
    grip_rel = grip_pos[:, :2] - object_pos[:, :2]
    along = np.sum(grip_rel * direction, axis=-1)                         # < 0: behind the block
    signed_lateral = np.sum(grip_rel * normal, axis=-1)
    lateral = np.abs(signed_lateral)
    approach_xy = object_pos[:, :2] - direction * settings["approach_offset"][:, None]
    travel_z = object_pos[:, 2] + settings["lift_height"]
    push_z = object_pos[:, 2] + settings["push_height"]
    grip_height = grip_pos[:, 2] - object_pos[:, 2]

    low = grip_height < 0.02                          # below the block's top face (0.025)
    behind = along < -0.02
    aligned = behind & (lateral < settings["lateral_tolerance"])
    pushing = low & aligned
    near_approach = np.linalg.norm(grip_pos[:, :2] - approach_xy, axis=-1) < 0.012
    near_block = np.linalg.norm(grip_rel, axis=-1) < 0.1
    lifting = ~pushing & ~near_approach & near_block & (grip_pos[:, 2] < travel_z - 0.015)

    target = np.empty_like(grip_pos)
    # travel (default): to the approach point at travel height
    target[:, :2] = approach_xy
    target[:, 2] = travel_z
    # descend: over the approach point, go down to pushing height
    target[near_approach, 2] = push_z[near_approach]
    # lift: straight up first, so the gripper never sweeps through the block
    target[lifting, :2] = grip_pos[lifting, :2]
    # push: track the contact point behind the block, led along the line (the lead sets the
    # speed), and aim past the line by `steering` x the lateral offset: a block pushed off-centre
    # drifts sideways, and over-correcting turns it back toward the goal
    lead = np.minimum(goal_distance, settings["push_lead"][:, None])
    push_target_xy = (object_pos[:, :2] + direction * (lead - _CONTACT_OFFSET_M)
                      - normal * (settings["steering"] * signed_lateral)[:, None])
    target[pushing, :2] = push_target_xy[pushing]
    target[pushing, 2] = push_z[pushing]

    actions = np.clip(gain * (target - grip_pos), -1.0, 1.0)
    speed = np.linalg.norm(actions, axis=-1, keepdims=True)
    cap = np.where(pushing[:, None], settings["max_push_speed"][:, None], np.inf)
    actions = actions * np.minimum(1.0, cap / np.maximum(speed, 1e-12))
    # hold once there, and near the goal rather stay than start a re-approach that may knock it
    arrived = (goal_distance[:, 0] < _HOLD_RADIUS_M) | (~pushing & (goal_distance[:, 0] < _NO_REAPPROACH_RADIUS_M))
    actions[arrived] = 0.0
    return actions


class ScriptedExpert:
    """The scripted pushing expert for one env: ``act(obs_dict) -> action (4,)``.

    ``settings`` defaults to the nominal :class:`ExpertSettings`; demonstrations use
    ``ExpertSettings.for_episode(seed)``. The fourth action channel (gripper) is always 0.
    """

    def __init__(self, settings: ExpertSettings | None = None):
        self.settings = settings if settings is not None else ExpertSettings()
        self._stacked = _stack_settings([self.settings])

    def act(self, obs_dict: dict) -> np.ndarray:
        obs = policy_observation(obs_dict)
        if obs.shape != (OBS_DIM,):
            raise ValueError(f"ScriptedExpert.act takes one env's observation dict, got {obs.shape}")
        action = np.zeros(ENV_ACTION_DIM)
        action[:3] = expert_actions(obs[None, 0:3], obs[None, 3:6], obs[None, 25:28], self._stacked)[0]
        return action


# --------------------------------------------------------------------------------------------
# Policies and evaluation
# --------------------------------------------------------------------------------------------

@runtime_checkable
class BatchPolicy(Protocol):
    """What :func:`evaluate` needs: ``reset(batch_size)`` then ``act(obs (B, 28) float32) -> (B, 3)``."""

    def reset(self, batch_size: int) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


class ExpertPolicy:
    """The scripted expert as a :class:`BatchPolicy` that reads the 28-D vector (one settings set
    for every row). It sees exactly what a learnt policy sees, noise included."""

    def __init__(self, settings: ExpertSettings | None = None):
        self.settings = settings if settings is not None else ExpertSettings()
        self._stacked: dict[str, np.ndarray] = {}

    def reset(self, batch_size: int) -> None:
        self._stacked = _stack_settings([self.settings] * batch_size)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        return expert_actions(obs[:, 0:3], obs[:, 3:6], obs[:, 25:28], self._stacked)


class ZeroPolicy:
    """Sends no motion (a baseline with a known outcome: the block never moves)."""

    def reset(self, batch_size: int) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros((len(obs), ACTION_DIM))


@dataclass
class EvaluationResult:
    """Per-episode outcomes of :func:`evaluate` (so later code can bootstrap).

    ====================== =================== ===============================================
    field                  shape               meaning
    ====================== =================== ===============================================
    seeds                  ``(n,)``            env seed of each episode (``seed + k``)
    success                ``(n,)`` bool       ``is_success`` at the last (50th) step
    final_distance         ``(n,)``            block-goal distance at the last step, m
    obs_noise_std          float               std of the observation noise, raw units
    observations           ``(n, 51, 28)``     clean observations (only if recorded)
    policy_observations    ``(n, 50, 28)``     what the policy saw (only if recorded)
    actions                ``(n, 50, 3)``      the policy's actions (only if recorded)
    ====================== =================== ===============================================
    """

    seeds: np.ndarray
    success: np.ndarray
    final_distance: np.ndarray
    obs_noise_std: float
    wall_time_s: float = 0.0
    observations: np.ndarray | None = field(default=None, repr=False)
    policy_observations: np.ndarray | None = field(default=None, repr=False)
    actions: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_episodes(self) -> int:
        return len(self.success)

    @property
    def success_rate(self) -> float:
        """Fraction of successful episodes, in [0, 1]."""
        return float(np.mean(self.success))

    @property
    def success_percent(self) -> float:
        """Success rate in percent, as the paper reports it."""
        return 100.0 * self.success_rate


def episode_noise(seed: int, n_episodes: int, obs_noise_std: float) -> np.ndarray:
    """The observation noise of episodes ``seed .. seed + n - 1``: ``(n, 50, 28)``.

    Episode ``k``'s draws come from ``default_rng((seed + k, stream))``: independent of the batch
    size and of the policy, and the same standard normals for every ``obs_noise_std``.
    """
    noise = np.empty((n_episodes, EPISODE_STEPS, OBS_DIM))
    for k in range(n_episodes):
        rng = np.random.default_rng([seed + k, _NOISE_STREAM])
        noise[k] = rng.standard_normal((EPISODE_STEPS, OBS_DIM))
    return noise * obs_noise_std


def evaluate(policy: BatchPolicy, n_episodes: int | None = None, seed: int = DEFAULT_TEST_SEED,
             obs_noise_std: float = 0.0, batch_size: int = 25, record: bool = False,
             envs: FetchPushBatch | None = None) -> EvaluationResult:
    """Success of ``policy`` over ``n_episodes`` FetchPush episodes (env seeds ``seed + k``).

    ``n_episodes`` defaults to :func:`n_test_episodes` (100; 10 in the quick profile). Episodes run
    ``batch_size`` at a time in lockstep, one ``policy.reset(B)`` per batch and one
    ``policy.act(obs (B, 28) float32)`` per step; ``obs`` is the clean observation plus Gaussian
    noise of std ``obs_noise_std`` (the simulator never sees it). ``record=True`` keeps the
    trajectories (see :class:`EvaluationResult`). ``envs`` reuses a :class:`FetchPushBatch`
    (default: :func:`shared_batch`).
    """
    import time

    if not isinstance(policy, BatchPolicy):
        raise ValueError(f"policy must have reset(batch_size) and act(obs), got {type(policy).__name__}")
    n_episodes = n_test_episodes() if n_episodes is None else _check_count(n_episodes, "n_episodes")
    seed = _check_seed(seed)
    batch_size = _check_count(batch_size, "batch_size")
    obs_noise_std = float(obs_noise_std)
    if not np.isfinite(obs_noise_std) or obs_noise_std < 0:
        raise ValueError(f"obs_noise_std must be a finite number >= 0, got {obs_noise_std!r}")
    batch_size = min(batch_size, n_episodes)
    if envs is None:
        envs = shared_batch(batch_size)
    elif envs.n_envs < batch_size:
        raise ValueError(f"envs holds {envs.n_envs} envs, fewer than batch_size={batch_size}")

    start_time = time.perf_counter()
    seeds = seed + np.arange(n_episodes)
    success = np.zeros(n_episodes, dtype=bool)
    final_distance = np.zeros(n_episodes)
    if record:
        observations = np.zeros((n_episodes, EPISODE_STEPS + 1, OBS_DIM))
        policy_observations = np.zeros((n_episodes, EPISODE_STEPS, OBS_DIM), dtype=np.float32)
        actions_taken = np.zeros((n_episodes, EPISODE_STEPS, ACTION_DIM))
    for first in range(0, n_episodes, batch_size):
        rows = slice(first, min(first + batch_size, n_episodes))
        batch_seeds = seeds[rows]
        n_batch = len(batch_seeds)
        noise = episode_noise(int(batch_seeds[0]), n_batch, obs_noise_std) if obs_noise_std > 0 else None
        obs = envs.reset(batch_seeds)
        policy.reset(n_batch)
        for t in range(EPISODE_STEPS):
            seen = (obs + noise[:, t]) if noise is not None else obs
            seen = seen.astype(np.float32)
            actions = np.asarray(policy.act(seen))
            if actions.shape != (n_batch, ACTION_DIM) or not np.all(np.isfinite(actions)):
                raise ValueError(
                    f"policy.act returned {actions.shape} (finite: {bool(np.all(np.isfinite(actions)))}); "
                    f"expected finite ({n_batch}, {ACTION_DIM})"
                )
            if record:
                observations[rows, t] = obs
                policy_observations[rows, t] = seen
                actions_taken[rows, t] = actions
            obs = envs.step(actions.astype(np.float64))
        if record:
            observations[rows, EPISODE_STEPS] = obs
        success[rows] = envs.success()
        final_distance[rows] = envs.goal_distance()
    return EvaluationResult(
        seeds=seeds, success=success, final_distance=final_distance, obs_noise_std=obs_noise_std,
        wall_time_s=time.perf_counter() - start_time,
        observations=observations if record else None,
        policy_observations=policy_observations if record else None,
        actions=actions_taken if record else None,
    )


def evaluate_noise_curve(policy: BatchPolicy, noise_levels=NOISE_LEVELS, n_episodes: int | None = None,
                         seed: int = DEFAULT_TEST_SEED, batch_size: int = 25) -> list[EvaluationResult]:
    """:func:`evaluate` at each noise std of ``noise_levels`` (same episodes for every level)."""
    levels = _check_noise_levels(noise_levels)
    n_episodes = n_test_episodes() if n_episodes is None else _check_count(n_episodes, "n_episodes")
    envs = shared_batch(min(_check_count(batch_size, "batch_size"), n_episodes))
    return [evaluate(policy, n_episodes, seed, float(std), batch_size, envs=envs) for std in levels]


def _check_noise_levels(noise_levels) -> np.ndarray:
    levels = np.asarray(noise_levels, dtype=float)
    if levels.ndim != 1 or len(levels) < 2 or not np.all(np.isfinite(levels)) or np.any(levels < 0) \
            or np.any(np.diff(levels) <= 0):
        raise ValueError(f"noise_levels must be >= 2 finite, non-negative, increasing stds, got {noise_levels!r}")
    return levels


# --------------------------------------------------------------------------------------------
# Demonstrations
# --------------------------------------------------------------------------------------------

_DEMO_ARRAYS = ("observations", "actions", "episode_ids", "episode_starts", "seeds", "expert_settings")


@dataclass
class Demonstrations:
    """Successful scripted-expert episodes, concatenated.

    ================ ================ ==================================================
    field            shape            meaning
    ================ ================ ==================================================
    observations     ``(N, 28)``      policy observation before each action (float32)
    actions          ``(N, 3)``       the expert's action, [-1, 1] units (float32)
    episode_ids      ``(N,)``         which episode (0..E-1) each step belongs to
    episode_starts   ``(E + 1,)``     episode ``e`` is rows ``starts[e]:starts[e+1]``
    seeds            ``(E,)``         env seed of each kept episode
    expert_settings  ``(E, S)``       the expert's settings, columns ``settings_names``
    ================ ================ ==================================================

    ``N = 50 E`` (every episode has 50 steps). ``rejected_seeds`` were tried and failed.
    """

    observations: np.ndarray
    actions: np.ndarray
    episode_ids: np.ndarray
    episode_starts: np.ndarray
    seeds: np.ndarray
    expert_settings: np.ndarray
    settings_names: tuple[str, ...] = ExpertSettings.names()
    rejected_seeds: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    collection_seed: int = 0
    env_id: str = ENV_ID
    versions: dict = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    @property
    def n_episodes(self) -> int:
        return len(self.seeds)

    def padded(self) -> tuple[np.ndarray, np.ndarray]:
        """``(observations (E, 50, 28), actions (E, 50, 3))`` (all episodes have 50 steps)."""
        return (self.observations.reshape(self.n_episodes, EPISODE_STEPS, OBS_DIM),
                self.actions.reshape(self.n_episodes, EPISODE_STEPS, ACTION_DIM))

    def subset(self, episodes) -> "Demonstrations":
        """The demonstrations of the given episode indices (e.g. a data fraction), renumbered."""
        episodes = np.asarray(episodes, dtype=int)
        if episodes.ndim != 1 or np.any(episodes < 0) or np.any(episodes >= self.n_episodes):
            raise ValueError(f"episode indices must be in [0, {self.n_episodes}), got {episodes!r}")
        obs, act = self.padded()
        n = len(episodes)
        return Demonstrations(
            observations=obs[episodes].reshape(-1, OBS_DIM), actions=act[episodes].reshape(-1, ACTION_DIM),
            episode_ids=np.repeat(np.arange(n), EPISODE_STEPS),
            episode_starts=np.arange(n + 1) * EPISODE_STEPS, seeds=self.seeds[episodes],
            expert_settings=self.expert_settings[episodes], settings_names=self.settings_names,
            rejected_seeds=self.rejected_seeds, collection_seed=self.collection_seed,
            env_id=self.env_id, versions=dict(self.versions), format_version=self.format_version,
        )


def run_expert_episodes(seeds, envs: FetchPushBatch | None = None):
    """Run the randomised expert (settings from :meth:`ExpertSettings.for_episode`) on env seeds
    ``seeds (B,)`` in lockstep.

    Returns ``observations (B, 50, 28)``, ``actions (B, 50, 3)``, ``success (B,)`` and the list of
    the B :class:`ExpertSettings`.
    """
    seeds = np.asarray(seeds, dtype=np.int64)
    envs = shared_batch(len(seeds)) if envs is None else envs
    settings = [ExpertSettings.for_episode(int(s)) for s in seeds]
    stacked = _stack_settings(settings)
    observations = np.zeros((len(seeds), EPISODE_STEPS, OBS_DIM))
    actions = np.zeros((len(seeds), EPISODE_STEPS, ACTION_DIM))
    obs = envs.reset(seeds)
    for t in range(EPISODE_STEPS):
        observations[:, t] = obs
        actions[:, t] = expert_actions(obs[:, 0:3], obs[:, 3:6], obs[:, 25:28], stacked)
        obs = envs.step(actions[:, t])
    return observations, actions, envs.success().copy(), settings


def collect_demonstrations(n_episodes: int, seed: int = TRAIN_SEEDS.start,
                           seed_range: SeedRange = TRAIN_SEEDS, batch_size: int = 25,
                           max_attempts: int | None = None) -> Demonstrations:
    """``n_episodes`` successful scripted-expert episodes, trying env seeds ``seed, seed + 1, ...``.

    Each episode's expert settings come from :meth:`ExpertSettings.for_episode` (its env seed), so
    the result depends only on ``seed`` and ``n_episodes``, not on ``batch_size``. Failed episodes
    are dropped (their seeds kept in ``rejected_seeds``). Every tried seed must lie in
    ``seed_range`` (ValueError otherwise); at most ``max_attempts`` (default ``2 n + 10``) seeds are
    tried before a RuntimeError.
    """
    n_episodes = _check_count(n_episodes, "n_episodes")
    seed = _check_seed(seed)
    batch_size = _check_count(batch_size, "batch_size")
    max_attempts = 2 * n_episodes + 10 if max_attempts is None else _check_count(max_attempts, "max_attempts")
    seed_range.check(seed, 1)
    envs = shared_batch(min(batch_size, n_episodes))
    kept_obs, kept_actions, kept_seeds, kept_settings, rejected = [], [], [], [], []
    next_seed = seed
    while len(kept_seeds) < n_episodes:
        if next_seed - seed >= max_attempts:
            raise RuntimeError(
                f"only {len(kept_seeds)} of {n_episodes} expert episodes succeeded in {max_attempts} attempts"
            )
        n_batch = min(envs.n_envs, n_episodes - len(kept_seeds), seed + max_attempts - next_seed)
        batch_seeds = np.arange(next_seed, next_seed + n_batch)
        seed_range.check(int(batch_seeds[0]), n_batch)
        next_seed += n_batch
        observations, actions, success, settings = run_expert_episodes(batch_seeds, envs)
        for b in range(n_batch):
            if success[b]:
                kept_obs.append(observations[b])
                kept_actions.append(actions[b])
                kept_seeds.append(int(batch_seeds[b]))
                kept_settings.append(settings[b].as_array())
            else:
                rejected.append(int(batch_seeds[b]))
    n_kept = len(kept_seeds)
    return Demonstrations(
        observations=np.concatenate(kept_obs).astype(np.float32),
        actions=np.concatenate(kept_actions).astype(np.float32),
        episode_ids=np.repeat(np.arange(n_kept), EPISODE_STEPS),
        episode_starts=np.arange(n_kept + 1) * EPISODE_STEPS,
        seeds=np.array(kept_seeds, dtype=np.int64),
        expert_settings=np.stack(kept_settings),
        rejected_seeds=np.array(rejected, dtype=np.int64),
        collection_seed=seed,
        versions=_env_versions(),
    )


def _env_versions() -> dict:
    return {name: version for name, version in package_versions().items()
            if name in ("latentpi_lite", "numpy", "mujoco", "gymnasium", "gymnasium-robotics")}


def save_demonstrations(demos: Demonstrations, path: str | os.PathLike) -> Path:
    """Write ``demos`` to a versioned ``.npz`` atomically (no pickles); returns the path."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"demonstration files end in .npz, got {path}")
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        format_version=np.array(demos.format_version),
        observations=demos.observations, actions=demos.actions, episode_ids=demos.episode_ids,
        episode_starts=demos.episode_starts, seeds=demos.seeds, expert_settings=demos.expert_settings,
        settings_names=np.array(demos.settings_names), rejected_seeds=demos.rejected_seeds,
        collection_seed=np.array(demos.collection_seed), env_id=np.array(demos.env_id),
        versions=np.array(json.dumps(demos.versions, sort_keys=True)),
    )
    return atomic_write_bytes(path, buffer.getvalue())


def load_demonstrations(path: str | os.PathLike) -> Demonstrations:
    """Read and validate a file written by :func:`save_demonstrations`.

    Raises ValueError naming the path and the field when the file is not such a file, has another
    format version, lacks a field, or has inconsistent shapes or episode boundaries.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such demonstration file")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except Exception as error:  # noqa: BLE001 - any unreadable file is the same user error
        raise ValueError(f"{path}: not a readable .npz demonstration file ({error})") from error
    required = ("format_version", *_DEMO_ARRAYS, "settings_names", "rejected_seeds",
                "collection_seed", "env_id", "versions")
    missing = [name for name in required if name not in arrays]
    if missing:
        raise ValueError(f"{path}: missing field(s) {missing}")
    version = int(arrays["format_version"])
    if version != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {version}, this package reads {FORMAT_VERSION}")

    def fail(field_name: str, problem: str):
        raise ValueError(f"{path}: field {field_name!r} {problem}")

    observations, actions = arrays["observations"], arrays["actions"]
    episode_ids, starts, seeds = arrays["episode_ids"], arrays["episode_starts"], arrays["seeds"]
    settings, names = arrays["expert_settings"], tuple(str(n) for n in arrays["settings_names"])
    if observations.ndim != 2 or observations.shape[1] != OBS_DIM:
        fail("observations", f"has shape {observations.shape}, expected (N, {OBS_DIM})")
    n_steps = observations.shape[0]
    if actions.shape != (n_steps, ACTION_DIM):
        fail("actions", f"has shape {actions.shape}, expected ({n_steps}, {ACTION_DIM})")
    if not (np.all(np.isfinite(observations)) and np.all(np.isfinite(actions))):
        fail("observations/actions", "holds non-finite values")
    if seeds.ndim != 1 or len(seeds) < 1:
        fail("seeds", f"has shape {seeds.shape}, expected (E,) with E >= 1")
    n_episodes = len(seeds)
    expected_starts = np.arange(n_episodes + 1) * EPISODE_STEPS
    if starts.shape != expected_starts.shape or not np.array_equal(starts, expected_starts) \
            or n_steps != EPISODE_STEPS * n_episodes:
        fail("episode_starts", f"{starts.tolist()[:5]}... does not split {n_steps} steps into "
                               f"{n_episodes} episodes of {EPISODE_STEPS}")
    if not np.array_equal(episode_ids, np.repeat(np.arange(n_episodes), EPISODE_STEPS)):
        fail("episode_ids", "does not match episode_starts")
    if names != ExpertSettings.names():
        fail("settings_names", f"is {names}, expected {ExpertSettings.names()}")
    if settings.shape != (n_episodes, len(names)):
        fail("expert_settings", f"has shape {settings.shape}, expected ({n_episodes}, {len(names)})")
    env_id = str(arrays["env_id"])
    if env_id != ENV_ID:
        fail("env_id", f"is {env_id!r}, expected {ENV_ID!r}")
    return Demonstrations(
        observations=observations, actions=actions, episode_ids=episode_ids, episode_starts=starts,
        seeds=seeds, expert_settings=settings, settings_names=names,
        rejected_seeds=arrays["rejected_seeds"], collection_seed=int(arrays["collection_seed"]),
        env_id=env_id, versions=json.loads(str(arrays["versions"])), format_version=version,
    )


def demonstrations_sha256(demos: Demonstrations) -> str:
    """sha256 (hex) of what a model is trained and checked on: the observations, actions, episode
    seeds, expert settings and their names, with dtypes and shapes.

    A hash of the content, not of the ``.npz`` bytes (which hold zip timestamps and package
    versions), so re-collecting the same episodes gives the same hash.
    """
    digest = hashlib.sha256(f"latentpi_lite.demonstrations/{demos.format_version}".encode())
    for name in ("observations", "actions", "seeds", "expert_settings"):
        array = np.ascontiguousarray(getattr(demos, name))
        digest.update(f"|{name}:{array.dtype.str}:{array.shape}|".encode())
        digest.update(array.tobytes())
    digest.update(json.dumps(list(demos.settings_names)).encode())
    return digest.hexdigest()


#: The MuJoCo model of FetchPush-v4 in gymnasium-robotics' package: the scene, the robot, its
#: meshes and textures (paths relative to ``gymnasium_robotics/envs/assets``).
ROBOT_MODEL_FILES = ("fetch/push.xml", "fetch/shared.xml", "fetch/robot.xml", "stls/fetch", "textures")


@functools.lru_cache(maxsize=1)
def robot_model_sha256() -> str:
    """sha256 (hex) over :data:`ROBOT_MODEL_FILES` (each file's relative path and bytes, sorted):
    what the evaluation rollouts simulate. Read once per process (about 2 MB)."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ValueError("gymnasium-robotics is not installed: FetchPush needs it (see environment.txt)")
    assets = Path(list(spec.submodule_search_locations)[0]) / "envs" / "assets"
    files = []
    for name in ROBOT_MODEL_FILES:
        entry = assets / name
        if entry.is_dir():
            files += sorted(path for path in entry.rglob("*") if path.is_file())
        elif entry.is_file():
            files.append(entry)
        else:
            raise ValueError(f"the FetchPush robot model is incomplete: {entry} is missing")
    digest = hashlib.sha256()
    for path in sorted(files):
        digest.update(f"|{path.relative_to(assets).as_posix()}|".encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


# --------------------------------------------------------------------------------------------
# Measurement (not a test): `python -m latentpi_lite.tasks.fetchpush`
# --------------------------------------------------------------------------------------------

def measure_expert(n_seeds: int = 200, seed: int = DEFAULT_TEST_SEED, noise_levels=NOISE_LEVELS,
                   n_noise_episodes: int = 100) -> dict:
    """The expert's success on fresh seeds (randomised, as in collection, and nominal via
    :func:`evaluate`) and the nominal expert's success per noise level."""
    n_success = 0
    for first in range(seed, seed + n_seeds, 25):
        n_success += int(run_expert_episodes(np.arange(first, min(first + 25, seed + n_seeds)),
                                             shared_batch(25))[2].sum())
    nominal = evaluate(ExpertPolicy(), n_seeds, seed)
    curve = evaluate_noise_curve(ExpertPolicy(), noise_levels, n_noise_episodes, seed)
    return {
        "randomised_expert_success": n_success / n_seeds,
        "nominal_expert_success": nominal.success_rate,
        "noise_curve_percent": {float(r.obs_noise_std): r.success_percent for r in curve},
    }


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="Measure the scripted expert (success, noise curve).")
    parser.add_argument("--seeds", type=int, default=200, help="fresh seeds for the success rate")
    parser.add_argument("--noise-episodes", type=int, default=100, help="episodes per noise level")
    args = parser.parse_args()
    measured = measure_expert(args.seeds, n_noise_episodes=args.noise_episodes)
    print(json.dumps(measured, indent=2))
    levels = list(measured["noise_curve_percent"])
    print("robustness AUC of the nominal expert:",
          round(robustness_auc(levels, list(measured["noise_curve_percent"].values())), 2))
