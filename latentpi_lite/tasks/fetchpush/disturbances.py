"""FetchPush disturbances (Table III): actuation bias, actuation drift and sensor offset.

A :class:`Disturbance` is one kind at one level; :func:`~latentpi_lite.tasks.fetchpush.evaluation.evaluate`
applies it to a batch of ``B`` episodes with array operations (no loop over episodes):

=================== ============== ===========================================================
kind                level unit     what changes, in episode ``k``, at step ``t`` (0 .. 49)
=================== ============== ===========================================================
``actuation_bias``  action units   ``level * d_k`` is added to the commanded ``(dx, dy)`` the
                                   simulator receives (before the env's clip to [-1, 1])
``actuation_drift`` action units   the same, times ``t / 49``: it grows from 0 to ``level``
                                   over the episode
``sensor_offset``   metres         ``level * d_k`` is added to the ``(x, y)`` of every channel
                                   the policy sees that carries the block's or the goal's
                                   position (:data:`SENSOR_OFFSET_CHANNELS`)
=================== ============== ===========================================================

``d_k`` is a unit vector in the table plane, fixed per episode by its env seed
(:func:`episode_directions`), the same for every kind, level and method. One action unit is 5 cm
of commanded displacement per step. Actuation disturbances reach the simulator and never the
policy's observation; a sensor offset reaches the policy and never the simulator (DESIGN.md). A
sensor offset is a shifted camera frame: the block and the goal are seen shifted together, the
gripper (from the arm's joints) is not, so the block-minus-gripper channels shift with the block
and velocities do not change. :data:`DISTURBANCE_LEVELS` is the grid of Table III (why these
levels: docs/decisions.md, 'Table III: disturbances').
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from latentpi_lite.tasks.fetchpush.env import ACTION_DIM, EPISODE_STEPS, OBS_DIM, OBS_FIELDS
from latentpi_lite import validate

DISTURBANCE_KINDS = ("actuation_bias", "actuation_drift", "sensor_offset")

#: Unit of each kind's level.
DISTURBANCE_UNITS = {"actuation_bias": "action units (1 = 5 cm per step)",
                     "actuation_drift": "action units reached at the last step (1 = 5 cm per step)",
                     "sensor_offset": "m"}

#: Table III's levels, per kind (fixed before any method was evaluated): 10 %, 20 % and 40 % of
#: the command limit (|action| <= 1) for the actuation kinds, and of the 5 cm success radius for
#: the sensor offset.
DISTURBANCE_LEVELS: dict[str, tuple[float, ...]] = {
    "actuation_bias": (0.1, 0.2, 0.4),
    "actuation_drift": (0.1, 0.2, 0.4),
    "sensor_offset": (0.005, 0.01, 0.02),
}

#: Observation channels shifted by a sensor offset: ``(x channels, y channels)`` of the block's
#: position, the block-minus-gripper vector and the goal.
SENSOR_OFFSET_CHANNELS: tuple[tuple[int, ...], tuple[int, ...]] = tuple(
    tuple(OBS_FIELDS[name].start + axis for name in ("object_pos", "object_rel_pos", "desired_goal"))
    for axis in (0, 1))

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0      # Weyl sequence step: consecutive seeds spread evenly


def episode_directions(seeds) -> np.ndarray:
    """Unit vectors ``(n, 2)`` in the table plane, one per env seed: angle ``2 pi frac(seed x phi)``
    (``phi`` the golden ratio's fraction), so consecutive test seeds cover every direction evenly
    and an episode's direction does not depend on the batch it runs in."""
    seeds = np.asarray(seeds, dtype=np.float64)
    angle = 2.0 * np.pi * np.mod(seeds * _GOLDEN, 1.0)
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


@dataclass(frozen=True)
class Disturbance:
    """One kind (:data:`DISTURBANCE_KINDS`) at one level (its unit: :data:`DISTURBANCE_UNITS`)."""

    kind: str
    level: float

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"disturbance kind must be one of {DISTURBANCE_KINDS}, got {self.kind!r}")
        level = self.level
        if not validate.is_number(level) \
                or not math.isfinite(float(level)) or level < 0:
            raise ValueError(f"disturbance level must be a finite number >= 0, got {level!r}")
        object.__setattr__(self, "level", float(level))

    def observation_offset(self, directions: np.ndarray) -> np.ndarray | None:
        """What is added to the policy's observation ``(B, 28)`` (constant over the episode), or
        None for the actuation kinds; ``directions``: ``(B, 2)`` from :func:`episode_directions`."""
        if self.kind != "sensor_offset":
            return None
        offset = np.zeros((len(directions), OBS_DIM))
        for axis, channels in enumerate(SENSOR_OFFSET_CHANNELS):
            offset[:, list(channels)] = self.level * directions[:, axis:axis + 1]
        return offset

    def action_offset(self, directions: np.ndarray, step: int) -> np.ndarray | None:
        """What is added to the command ``(B, 3)`` at ``step`` (0 .. 49), or None for the sensor
        offset; only ``dx`` and ``dy`` are disturbed."""
        if self.kind == "sensor_offset":
            return None
        scale = self.level if self.kind == "actuation_bias" else self.level * step / (EPISODE_STEPS - 1)
        offset = np.zeros((len(directions), ACTION_DIM))
        offset[:, :2] = scale * directions
        return offset


def check_disturbance_levels(levels: Mapping[str, object]) -> dict[str, tuple[float, ...]]:
    """``{kind: levels}`` checked (known kinds, in :data:`DISTURBANCE_KINDS` order; each a
    non-empty, strictly increasing tuple of finite levels > 0) and normalised to floats."""
    if not isinstance(levels, Mapping):
        raise ValueError(f"disturbance levels must be a {{kind: levels}} mapping, got {levels!r}")
    unknown = set(levels) - set(DISTURBANCE_KINDS)
    if unknown:
        raise ValueError(f"unknown disturbance kinds {sorted(unknown)}; kinds are {DISTURBANCE_KINDS}")
    checked = {}
    for kind in (kind for kind in DISTURBANCE_KINDS if kind in levels):
        try:
            values = np.asarray(levels[kind], dtype=float)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{kind} levels must be numbers, got {levels[kind]!r}") from error
        if values.ndim != 1 or len(values) < 1 or not np.all(np.isfinite(values)) or np.any(values <= 0) \
                or np.any(np.diff(values) <= 0):
            raise ValueError(f"{kind} levels must be >= 1 finite, positive, increasing numbers, got {levels[kind]!r}")
        checked[kind] = tuple(float(value) for value in values)
    return checked
