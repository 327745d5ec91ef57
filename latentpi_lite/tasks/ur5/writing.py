"""The arm writes a letter: the letter-to-table map, the paper's waypoint loop, a replay policy.

The paper deploys its letter model on a UR5: "we compute the immediate waypoint with the current
pose from the sensor and the predicted displacement from the model". :func:`write_letter`
reproduces that loop in simulation (kinematics only: the joints go where they are commanded,
plus optional noise).

:class:`LetterWorkspace` maps the letter's plane coordinates (``letters`` data units: x, y and the
cumulative pen force) onto the table: ``metres_per_unit`` (0.8 mm per data unit by default) in
the table plane, and the pen force onto a small **pen lift**: the pen tip is
``lift_m_per_unit * (contact_force - force)`` above the table, where ``contact_force`` is the
largest force in the data (there the pen touches the table). The map is affine and invertible,
so the loop can read the letter coordinates back from the measured pen tip (the sizes this gives:
docs/decisions.md, 'Tasks').

:func:`write_letter` runs the loop, one step per data step. Each step ``t``::

    p_t      = FK(q_t)                                  pen tip, metres (the "sensor")
    x_t      = workspace.to_letter(p_t)                 letter coordinates, data units
    a_t      = policy.act([position_scale.normalise(x_t), one_hot(letter)])      normalised
    w_t      = x_t + action_scale.denormalise(a_t)      the waypoint: current + displacement
    q_cmd    = IK(workspace.to_table(w_t), start=q_t)   joint command
    q_{t+1}  = clip(q_cmd + sigma_joint * eta_t)        plant noise on the joints, radians

It is written against the policy protocol (``policy.reset(batch_size)``, ``policy.act(obs (B,
obs_dim)) -> (B, 3)``), so :class:`ReplayPolicy` (the data's own displacements) tests it: without
noise its trail is the data letter, up to the IK tolerance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from latentpi_lite.tasks.ur5.kinematics import UnreachableTargetError, Ur5Arm
from latentpi_lite import validate


@dataclass(frozen=True)
class LetterWorkspace:
    """Affine map between letter coordinates (data units) and pen-tip positions (metres).

    ``letter (..., 3) = (x, y, pen_force)`` ->  table point::

        world_x = origin_xy_m[0] - metres_per_unit * x        (letter x to the viewer's right
        world_y = origin_xy_m[1] - metres_per_unit * y         and letter y up, seen from the
                                                               front of the robot, looking at -y)
        world_z = table_height_m + lift_m_per_unit * (contact_force - pen_force)

    ``contact_force`` is where the pen touches the table; smaller forces lift it (pen lift, not
    line width, shows the force). Build one with :meth:`centred_on`.
    """

    origin_xy_m: tuple[float, float] = (-0.13, 0.45)
    metres_per_unit: float = 8e-4       # 0.8 mm per data unit: a typical m is 8 cm wide
    lift_m_per_unit: float = 1e-4       # 0.1 mm of lift per unit of pen force below contact
    contact_force: float = 0.0          # data units
    table_height_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("metres_per_unit", "lift_m_per_unit"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number of metres, got {value!r}")
        values = (*self.origin_xy_m, self.contact_force, self.table_height_m)
        if len(self.origin_xy_m) != 2 or not np.all(np.isfinite(values)):
            raise ValueError(f"origin_xy_m must be 2 finite numbers and contact_force, table_height_m "
                             f"finite, got {self.origin_xy_m}, {self.contact_force}, {self.table_height_m}")

    @classmethod
    def centred_on(cls, sequences, center_xy_m: Sequence[float] = (-0.13, 0.45), *,
                   metres_per_unit: float = 8e-4, lift_m_per_unit: float = 1e-4,
                   table_height_m: float = 0.0) -> LetterWorkspace:
        """The middle of the data's position range (``sequences.position_scale.center``) at
        ``center_xy_m``; contact at the data's largest pen force (no data step goes below the table)."""
        center = sequences.position_scale.center
        highest_force = float(center[2] + sequences.position_scale.half_range[2])
        origin = (float(center_xy_m[0] + metres_per_unit * center[0]),
                  float(center_xy_m[1] + metres_per_unit * center[1]))
        return cls(origin_xy_m=origin, metres_per_unit=metres_per_unit, lift_m_per_unit=lift_m_per_unit,
                   contact_force=highest_force, table_height_m=table_height_m)

    def to_table(self, letter: Any) -> np.ndarray:
        """``letter (..., 3)`` data units -> pen-tip points ``(..., 3)`` metres."""
        letter = np.asarray(letter, dtype=np.float64)
        if letter.shape[-1:] != (3,):
            raise ValueError(f"letter coordinates need a last axis of 3 (x, y, force), got {letter.shape}")
        return np.stack([
            self.origin_xy_m[0] - self.metres_per_unit * letter[..., 0],
            self.origin_xy_m[1] - self.metres_per_unit * letter[..., 1],
            self.table_height_m + self.lift_m_per_unit * (self.contact_force - letter[..., 2]),
        ], axis=-1)

    def to_letter(self, point_m: Any) -> np.ndarray:
        """The inverse of :meth:`to_table`: ``(..., 3)`` metres -> data units."""
        point = np.asarray(point_m, dtype=np.float64)
        if point.shape[-1:] != (3,):
            raise ValueError(f"points need a last axis of 3 (x, y, z metres), got {point.shape}")
        return np.stack([
            (self.origin_xy_m[0] - point[..., 0]) / self.metres_per_unit,
            (self.origin_xy_m[1] - point[..., 1]) / self.metres_per_unit,
            self.contact_force - (point[..., 2] - self.table_height_m) / self.lift_m_per_unit,
        ], axis=-1)


class ReplayPolicy:
    """Plays back given normalised displacements, ignoring what it sees (a test and teaching aid).

    ``actions (T, 3)`` normalised units (e.g. ``sequences.actions[i]``); step ``t`` of every
    rollout in the batch gets ``actions[t]``. Same protocol as :class:`latentpi_lite.core.policy.SkillPolicy`.
    """

    def __init__(self, actions: Any, obs_dim: int | None = None) -> None:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.ndim != 2 or actions.shape[1] != 3 or actions.shape[0] < 1:
            raise ValueError(f"actions must be (T >= 1, 3), got {actions.shape}")
        self.actions = actions
        self.obs_dim = obs_dim
        self.batch_size: int | None = None
        self.step = 0

    def reset(self, batch_size: int) -> None:
        validate.check_count(batch_size, "batch_size", 1)
        self.batch_size, self.step = int(batch_size), 0

    def act(self, obs: Any) -> np.ndarray:
        if self.batch_size is None:
            raise ValueError("call reset(batch_size) before act(obs)")
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[0] != self.batch_size or (
                self.obs_dim is not None and obs.shape[1] != self.obs_dim):
            raise ValueError(f"obs must be (B={self.batch_size}, obs_dim={self.obs_dim}), got {obs.shape}")
        if self.step >= len(self.actions):
            raise ValueError(f"replay has {len(self.actions)} actions; asked for step {self.step}")
        action = np.tile(self.actions[self.step], (self.batch_size, 1))
        self.step += 1
        return action


@dataclass(frozen=True, eq=False)
class WritingRun:
    """One letter written by the arm (made by :func:`write_letter`).

    ================== =============== ========================================================
    field              shape           meaning
    ================== =============== ========================================================
    qpos               ``(T, 6)``      joint angles at each step (radians); ``qpos[0]`` the start
    pen_tip_m          ``(T, 3)``      FK pen tip at each step (metres, world): the trail
    letter_positions   ``(T, 3)``      ``workspace.to_letter(pen_tip_m)``, data units
    observations       ``(T, obs_dim)`` what the policy saw
    actions            ``(T-1, 3)``    the policy's normalised displacements
    waypoints_m        ``(T-1, 3)``    commanded pen-tip targets (metres)
    ik_error_m         ``(T-1,)``      IK position residual of each command
    reference_m        ``(T_ref, 3)``  the training letter mapped onto the table, for comparison
    letter             str
    joint_noise_std    float           sigma of the plant noise on the joints (radians)
    ================== =============== ========================================================
    """

    qpos: np.ndarray
    pen_tip_m: np.ndarray
    letter_positions: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    waypoints_m: np.ndarray
    ik_error_m: np.ndarray
    reference_m: np.ndarray
    letter: str
    joint_noise_std: float
    workspace: LetterWorkspace = field(default_factory=LetterWorkspace)

    def trail_error_m(self) -> np.ndarray:
        """``(T,)`` distance of the trail to the reference at the same step (needs equal lengths)."""
        if len(self.reference_m) != len(self.pen_tip_m):
            raise ValueError(f"reference has {len(self.reference_m)} steps, the trail {len(self.pen_tip_m)}")
        return np.linalg.norm(self.pen_tip_m - self.reference_m, axis=-1)

    def letter_size_m(self) -> tuple[float, float]:
        """``(width, height)`` in metres of the training letter on the table (its x-y bounding
        box): the scale :meth:`trail_error_m` is read against."""
        extent = self.reference_m[:, :2].max(axis=0) - self.reference_m[:, :2].min(axis=0)
        return float(extent[0]), float(extent[1])


def reference_letter(sequences, letter: str, sample: int | str = "medoid") -> np.ndarray:
    """A training letter in data units, ``(T, 3)`` (``T`` = the shortest sample of that letter).

    ``sample``: an int picks that sample of the letter (0 = its first in ``sequences``);
    ``"mean"`` averages all its samples step by step (smooths the shape: the mean m looks like a
    zigzag); ``"medoid"`` (default) is the real sample closest to that mean (smallest mean
    distance per step), a typical letter that still looks like one.
    """
    if letter not in sequences.letter_key:
        raise ValueError(f"letter {letter!r} is not one of {sequences.letter_key}")
    rows = np.flatnonzero(sequences.labels == sequences.letter_key.index(letter))
    length = int(sequences.lengths[rows].min())
    samples = sequences.positions[rows, :length]                          # (n, T, 3)
    if isinstance(sample, str):
        if sample not in ("mean", "medoid"):
            raise ValueError(f"sample must be an int, 'mean' or 'medoid', got {sample!r}")
        mean = samples.mean(axis=0)
        if sample == "mean":
            return mean
        return samples[np.argmin(np.linalg.norm(samples - mean, axis=-1).mean(axis=1))]
    if not validate.is_int(sample) or not 0 <= sample < len(rows):
        raise ValueError(f"sample {sample!r} out of range: {len(rows)} samples of {letter!r}")
    return samples[sample]


def write_letter(arm: Ur5Arm, policy, sequences, letter: str, n_steps: int, *,
                 workspace: LetterWorkspace | None = None, joint_noise_std: float = 0.0,
                 seed: int = 0, reference: np.ndarray | None = None,
                 start_letter_position: Sequence[float] = (0.0, 0.0, 0.0)) -> WritingRun:
    """Write ``letter`` with the arm in closed loop (this module's docstring gives the loop), ``n_steps`` states.

    ============== ================== =====================================================
    argument       shape / type       meaning
    ============== ================== =====================================================
    arm            Ur5Arm             kinematics and IK
    policy         policy protocol    ``reset(1)`` is called, then one ``act`` per step
    sequences      LetterSequences    ``letter_key``, ``one_hot`` and the two scales the
                                      policy was trained with
    letter         str                one of ``sequences.letter_key``
    n_steps        int                states ``T``; ``T - 1`` actions are applied
    workspace      LetterWorkspace    default :meth:`LetterWorkspace.centred_on` (sequences)
    joint_noise    float              sigma of N(0, sigma^2) added to each joint command (rad)
    seed           int                seeds the joint noise (``numpy.random.default_rng``)
    reference      ``(T_ref, 3)``     the letter to draw beside the trail, data units
                                      (default: :func:`reference_letter`'s medoid)
    ============== ================== =====================================================

    The pen starts where the data starts (``start_letter_position``, the origin), reached by IK
    from the home pose. Raises :class:`UnreachableTargetError` if a waypoint cannot be reached.
    """
    _check_letter_steps_and_noise(sequences, letter, n_steps, joint_noise_std)
    workspace = LetterWorkspace.centred_on(sequences) if workspace is None else workspace
    reference = _checked_reference(sequences, letter, reference)
    one_hot = np.zeros(len(sequences.letter_key) if sequences.one_hot else 0)
    if sequences.one_hot:
        one_hot[sequences.letter_key.index(letter)] = 1.0
    rng = np.random.default_rng(seed)
    joint_noise = rng.standard_normal((n_steps - 1, 6))   # always drawn: same seed, same draws
    start_qpos = _start_pose(arm, workspace, start_letter_position)
    qpos, pen_tip, observations, actions, waypoints, ik_error = _waypoint_loop(
        arm, policy, sequences, workspace, one_hot, start_qpos, joint_noise_std * joint_noise)
    return WritingRun(qpos=qpos, pen_tip_m=pen_tip, letter_positions=workspace.to_letter(pen_tip),
                      observations=observations, actions=actions, waypoints_m=waypoints,
                      ik_error_m=ik_error, reference_m=workspace.to_table(reference), letter=letter,
                      joint_noise_std=float(joint_noise_std), workspace=workspace)


def _check_letter_steps_and_noise(sequences, letter: str, n_steps: int, joint_noise_std: float) -> None:
    """ValueError unless ``letter`` is one of the sequences' letters, ``n_steps`` an int >= 2 and
    ``joint_noise_std`` a finite number >= 0 (radians)."""
    if letter not in sequences.letter_key:
        raise ValueError(f"letter {letter!r} is not one of the policy's letters {sequences.letter_key}")
    validate.check_count(n_steps, "n_steps", 2)
    if not (np.isfinite(joint_noise_std) and joint_noise_std >= 0):
        raise ValueError(f"joint_noise_std must be finite and >= 0 radians, got {joint_noise_std!r}")


def _checked_reference(sequences, letter: str, reference) -> np.ndarray:
    """``reference`` as a ``(T_ref, 3)`` float array in data units (ValueError if not that shape);
    None gives :func:`reference_letter`'s medoid of ``letter``."""
    reference = reference_letter(sequences, letter) if reference is None else np.asarray(reference, float)
    if reference.ndim != 2 or reference.shape[1] != 3:
        raise ValueError(f"reference must be (T_ref, 3) data units, got {reference.shape}")
    return reference


def _start_pose(arm: Ur5Arm, workspace: LetterWorkspace, start_letter_position) -> np.ndarray:
    """The joint angles ``(6,)`` (radians) that put the pen at ``start_letter_position`` (data
    units), by IK from the home pose; :class:`UnreachableTargetError` (step 0) if none does."""
    start = arm.solve_ik(workspace.to_table(np.asarray(start_letter_position, float)), arm.home_qpos)
    if not start.success:
        raise UnreachableTargetError(start, step=0)
    return start.qpos


def _waypoint_loop(arm: Ur5Arm, policy, sequences, workspace: LetterWorkspace, one_hot: np.ndarray,
                   start_qpos: np.ndarray, joint_noise: np.ndarray) -> tuple[np.ndarray, ...]:
    """The paper's waypoint loop from ``start_qpos (6,)`` for ``T = len(joint_noise) + 1`` states:
    each step reads the pen tip, asks the policy for a displacement, and goes by IK to the
    waypoint, plus that step's ``joint_noise (T - 1, 6)`` (radians). Returns :class:`WritingRun`'s
    ``qpos (T, 6)``, ``pen_tip_m (T, 3)``, ``observations (T, 3 + K)``, ``actions (T - 1, 3)``,
    ``waypoints_m (T - 1, 3)`` and ``ik_error_m (T - 1,)``."""
    n_steps = len(joint_noise) + 1
    qpos = np.zeros((n_steps, 6))
    pen_tip = np.zeros((n_steps, 3))
    observations = np.zeros((n_steps, 3 + one_hot.size))
    actions = np.zeros((n_steps - 1, 3))
    waypoints = np.zeros((n_steps - 1, 3))
    ik_error = np.zeros(n_steps - 1)
    qpos[0] = start_qpos
    policy.reset(1)
    # A robot moves one waypoint at a time: this loop is over time by nature (one IK per step).
    for step in range(n_steps):
        pen_tip[step], _ = arm.forward(qpos[step])                      # read the "sensor"
        current = workspace.to_letter(pen_tip[step])
        observations[step] = np.concatenate([sequences.position_scale.normalise(current), one_hot])
        if step + 1 == n_steps:
            break
        actions[step] = _one_action(policy, observations[step])
        waypoints[step] = workspace.to_table(current + sequences.action_scale.denormalise(actions[step]))
        result = arm.solve_ik(waypoints[step], qpos[step])
        if not result.success:
            raise UnreachableTargetError(result, step=step)
        ik_error[step] = result.position_error_m
        qpos[step + 1] = np.clip(result.qpos + joint_noise[step], arm.joint_lower, arm.joint_upper)
    return qpos, pen_tip, observations, actions, waypoints, ik_error


def _one_action(policy, observation: np.ndarray) -> np.ndarray:
    """The policy's normalised displacement ``(3,)`` for one ``observation (obs_dim,)`` (a batch of
    one); ValueError if ``policy.act`` does not return ``(1, 3)``."""
    action = np.asarray(policy.act(observation[None]), dtype=np.float64)
    if action.shape != (1, 3):
        raise ValueError(f"policy.act returned shape {action.shape}, expected (1, 3)")
    return action[0]
