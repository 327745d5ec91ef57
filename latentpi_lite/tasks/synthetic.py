"""A fully known problem for notebook 02: a 2-D point mass driven by 3 known PI skills.

The plant is a kinematic point mass with a constant (per-episode) disturbance ``d``::

    x_{t+1} = x_t + dt (u_t + d)

The expert switches skill on the state: skill ``k`` is active while ``x_t[0]`` lies in the k-th
slab (``boundaries`` on the first coordinate), and skill ``k``'s goal lies in the next slab, so
every episode runs skill 0, then 1, then 2, which settles at its goal. Each skill is a PI
controller of the paper's form (Sec. III-A's PI law with the scaling of Eq. 6's mean: the current
goal against the last ``W`` states)::

    u_t = K_P,k (g_k - x_t) + K_I,k sum_{w<W} (g_k - x_{t-w})

The demonstrations record noisy observations ``o_t = x_t + noise`` and the commanded ``u_t``
(the disturbance is not in the recorded action, so the integral action is what explains the
demonstrations' compensation). Everything here is numpy; the only loop over time is the
simulation itself (a closed loop must be stepped).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment


def _array(values) -> np.ndarray:
    return np.asarray(values, dtype=float)


@dataclass(frozen=True)
class PointMassTask:
    """The true skill library and plant. Units: arbitrary position units, ``dt`` per step."""

    goals: np.ndarray = field(default_factory=lambda: _array([[0.0, 1.0], [2.0, -0.8], [2.4, 0.4]]))
    gain_p: np.ndarray = field(default_factory=lambda: _array([0.8, 1.0, 0.7]))      # K_P,k = gain_p[k] I
    gain_i: np.ndarray = field(default_factory=lambda: _array([0.05, 0.04, 0.06]))   # K_I,k = gain_i[k] I
    boundaries: tuple[float, float] = (-1.0, 1.0)   # x[0] thresholds between skills 0|1|2
    window: int = 10                                # W of the expert's integrator
    dt: float = 0.1                                 # integration step
    start_low: tuple[float, float] = (-3.0, -1.0)   # start positions uniform in this box ...
    start_high: tuple[float, float] = (-2.2, 1.0)   # ... (all in skill 0's slab)
    disturbance_max: float = 0.3                    # per-episode d uniform in a disk of this radius
    obs_noise_std: float = 0.02                     # observation noise std

    def __post_init__(self) -> None:
        if self.goals.shape != (3, 2):
            raise ValueError(f"goals must have shape (3, 2), got {self.goals.shape}")
        if self.window < 1:
            raise ValueError(f"window must be >= 1, got {self.window!r}")

    @property
    def n_skills(self) -> int:
        return len(self.goals)

    def skill_of(self, position: np.ndarray) -> np.ndarray:
        """The active skill for positions ``(..., 2)`` -> ``(...,)`` int."""
        return np.digitize(position[..., 0], self.boundaries)


class PIExpert:
    """The known switching PI controller, batched, with the same ``reset``/``act`` interface as
    :class:`latentpi_lite.core.policy.SkillPolicy` (it reads true positions, not noisy observations)."""

    def __init__(self, task: PointMassTask) -> None:
        self.task = task
        self.last_skill: np.ndarray | None = None

    def reset(self, batch_size: int) -> None:
        self._history = np.zeros((batch_size, 0, 2))

    def act(self, position: np.ndarray) -> np.ndarray:
        """``position (B, 2)`` -> ``u (B, 2)``; the window holds the last W positions."""
        task = self.task
        self._history = np.concatenate([self._history, position[:, None]], axis=1)[:, -task.window:]
        skill = task.skill_of(position)
        goal = task.goals[skill]                                           # (B, 2)
        error_sum = (goal[:, None] - self._history).sum(axis=1)
        self.last_skill = skill
        return task.gain_p[skill, None] * (goal - position) + task.gain_i[skill, None] * error_sum


@dataclass
class Rollouts:
    """Closed-loop episodes, padded to ``max_steps``.

    ``obs, actions, positions (N, T, 2)``, ``mask (N, T)`` bool, ``skills (N, T)`` int (the
    controller's active skill), ``disturbances (N, 2)``.
    """

    obs: np.ndarray
    actions: np.ndarray
    positions: np.ndarray
    mask: np.ndarray
    skills: np.ndarray
    disturbances: np.ndarray


def rollout(task: PointMassTask, controller, n_episodes: int, n_steps: int | tuple[int, int],
            seed: int, disturbance: np.ndarray | None = None, controller_sees_state: bool = False
            ) -> Rollouts:
    """Run ``controller`` (``reset(B)`` / ``act(obs)``) on ``n_episodes`` parallel episodes.

    ``n_steps`` an int, or ``(low, high)`` for lengths uniform in ``[low, high]`` (padded, masked).
    ``disturbance`` a fixed ``(2,)`` for every episode, or None for the task's random per-episode
    one. The controller gets the noisy observation, or the true position when
    ``controller_sees_state`` (the expert). Same seed -> same episodes.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes!r}")
    rng = np.random.default_rng(seed)
    low, high = (n_steps, n_steps) if np.isscalar(n_steps) else n_steps
    if not 1 <= low <= high:
        raise ValueError(f"n_steps must be >= 1 (or 1 <= low <= high), got {n_steps!r}")
    lengths = rng.integers(low, high + 1, size=n_episodes)
    position = rng.uniform(task.start_low, task.start_high, size=(n_episodes, 2))
    if disturbance is None:
        radius = task.disturbance_max * np.sqrt(rng.uniform(size=n_episodes))
        angle = rng.uniform(0, 2 * np.pi, size=n_episodes)
        disturbances = radius[:, None] * np.c_[np.cos(angle), np.sin(angle)]
    else:
        disturbances = np.broadcast_to(_array(disturbance), (n_episodes, 2)).copy()
    obs, actions, positions = (np.zeros((n_episodes, high, 2)) for _ in range(3))
    skills = np.zeros((n_episodes, high), dtype=int)
    controller.reset(n_episodes)
    for t in range(high):                                                  # the closed loop
        observation = position + task.obs_noise_std * rng.standard_normal(position.shape)
        action = np.asarray(controller.act(position if controller_sees_state else observation),
                            dtype=float)
        obs[:, t], actions[:, t], positions[:, t] = observation, action, position
        last_skill = getattr(controller, "last_skill", None)
        skills[:, t] = -1 if last_skill is None else last_skill
        position = position + task.dt * (action + disturbances)
    mask = np.arange(high)[None, :] < lengths[:, None]
    return Rollouts(obs=obs, actions=actions, positions=positions, mask=mask,
                    skills=skills, disturbances=disturbances)


def demonstrations(task: PointMassTask, n_episodes: int, seed: int,
                   n_steps: tuple[int, int] = (24, 36)) -> Rollouts:
    """Expert demonstrations with random per-episode disturbances; ``skills`` are the true labels."""
    return rollout(task, PIExpert(task), n_episodes, n_steps, seed, controller_sees_state=True)


def match_skills(predicted: np.ndarray, true: np.ndarray, n_predicted: int, n_true: int
                 ) -> tuple[float, np.ndarray]:
    """Permutation-invariant segmentation score by Hungarian matching.

    ``predicted, true (n,)`` integer labels. Returns the accuracy under the best one-to-one map
    of predicted skills onto true skills (unmatched predicted skills count as wrong) and
    ``mapping (n_true,)``: the predicted skill matched to each true skill (-1 if none).
    """
    predicted, true = np.asarray(predicted).ravel(), np.asarray(true).ravel()
    if predicted.shape != true.shape:
        raise ValueError(f"predicted {predicted.shape} and true {true.shape} labels differ in shape")
    counts = np.zeros((n_true, n_predicted))
    np.add.at(counts, (true, predicted), 1)
    rows, cols = linear_sum_assignment(counts, maximize=True)
    mapping = np.full(n_true, -1)
    mapping[rows] = cols
    return float(counts[rows, cols].sum() / len(true)), mapping


def chance_accuracy(predicted: np.ndarray, true: np.ndarray, n_predicted: int, n_true: int,
                    n_shuffles: int = 20, seed: int = 0) -> float:
    """:func:`match_skills` accuracy of the same predicted labels shuffled in time (chance level)."""
    rng = np.random.default_rng(seed)
    predicted = np.asarray(predicted).ravel()
    return float(np.mean([match_skills(rng.permutation(predicted), true, n_predicted, n_true)[0]
                          for _ in range(n_shuffles)]))


def steady_state_offset(runs: Rollouts, goal: np.ndarray, last_steps: int = 10) -> np.ndarray:
    """Distance of the mean of the last ``last_steps`` positions to ``goal``: ``(N,)``."""
    final = runs.positions[:, -last_steps:].mean(axis=1)
    return np.linalg.norm(final - _array(goal), axis=-1)
