"""FetchPush's environment: constants, env-seed ranges, the gym env and a lockstep batch of envs.

The task is gymnasium-robotics' ``FetchPush-v4`` (MuJoCo, ``n_substeps = 20``, 50-step episodes,
success when the block's centre is within 5 cm of the goal). The gripper is blocked: a policy
outputs end-effector displacements ``(dx, dy, dz)`` in the env's ``[-1, 1]`` units
(1 = 5 cm of mocap displacement per step); the env's fourth (gripper) channel is always sent as 0.

Policy observation (``OBS_DIM = 28``, metres unless said otherwise): the env's ``observation``
(25 numbers, layout in :data:`OBS_FIELDS`) followed by ``desired_goal`` (3)::

    0:3 grip_pos   3:6 object_pos   6:9 object_rel_pos   9:11 gripper_state   11:14 object_rot (rad)
    14:17 object_velp   17:20 object_velr   20:23 grip_velp   23:25 gripper_vel   25:28 desired_goal

(velocities are per env step, i.e. already multiplied by the 0.04 s step.)

Train, validation and test episodes use disjoint env-seed ranges (:data:`TRAIN_SEEDS`,
:data:`VALIDATION_SEEDS`, :data:`TEST_SEEDS`).

:class:`FetchPushBatch` steps ``B`` envs in lockstep without gym's wrappers: it does to the
simulator what ``env.step`` does, with cached MuJoCo ids and addresses, and reads the 28-D
observation straight from ``mjData`` into one preallocated ``(B, 28)`` array
(``tests/test_fetchpush.py`` checks it reproduces ``env.step``'s observations; why, and how fast:
docs/decisions.md, 'Tasks'). :func:`robot_model_sha256` hashes the MuJoCo model files that the
rollouts simulate.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from latentpi_lite import validate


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


N_TEST_EPISODES = 100
"""Test episodes per trained model when a caller gives none: the paper's granularity (1 %)."""


def check_seed(seed, what: str = "seed") -> int:
    """``int(seed)`` if it is an int >= 0 (an env seed), else ValueError naming ``what``."""
    if not validate.is_int(seed) or seed < 0:
        raise ValueError(f"{what} must be a non-negative int, got {seed!r}")
    return int(seed)


def make_env(**kwargs):
    """``gym.make("FetchPush-v4", **kwargs)`` after registering gymnasium-robotics (slow: reuse
    envs through :func:`shared_batch`)."""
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
    mocap update, ``mj_step(n_substeps)``, the step callback's finger pinning and ``mj_forward``) and
    :meth:`read_observation` computes the same numbers as ``_get_obs`` (same MuJoCo Jacobian calls,
    same Euler conversion) with cached ids.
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

        n_envs = validate.check_count(n_envs, "n_envs")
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
            stepper.reset(check_seed(int(seed)))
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
    n_envs = validate.check_count(n_envs, "n_envs")
    if n_envs not in _SHARED_BATCHES:
        _SHARED_BATCHES[n_envs] = FetchPushBatch(n_envs)
    return _SHARED_BATCHES[n_envs]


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
