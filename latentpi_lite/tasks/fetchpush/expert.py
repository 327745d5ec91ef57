"""FetchPush's scripted pushing expert: its settings, the batched state feedback, a one-env wrapper.

The paper's demonstrations were never published, so :class:`ScriptedExpert` makes them: lift,
move behind the block on the block-goal line, descend, push. Each demonstration draws its own
gains and offsets (:meth:`ExpertSettings.for_episode`, deterministic in the env seed) so the data
is varied. :func:`expert_actions` is the whole controller, batched over ``B`` envs (how well it
does: docs/decisions.md, 'Tasks').
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from latentpi_lite.tasks.fetchpush.env import ENV_ACTION_DIM, OBS_DIM, check_seed, policy_observation

_EXPERT_STREAM = 0xE4E7          # ... and of the per-episode expert-settings seed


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
        return cls.sample(np.random.default_rng([check_seed(env_seed, "env_seed"), _EXPERT_STREAM]))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, name) for name in self.names()])


def stack_settings(settings: list[ExpertSettings]) -> dict[str, np.ndarray]:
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
    it is sensitive to observation noise (docs/decisions.md, 'Tasks').
    """
    geometry = _push_geometry(grip_pos, object_pos, goal, settings)
    pushing, near_approach, lifting = _phases(grip_pos, geometry, settings)
    target = _target(grip_pos, object_pos, geometry, pushing, near_approach, lifting, settings)
    return _actions_toward(target, grip_pos, geometry.goal_distance, pushing, settings)


@dataclass(frozen=True)
class _PushGeometry:
    """Where the gripper is relative to the block and its push line, per env (metres).

    ``goal_distance (B, 1)`` block to goal in the table plane; ``direction``, ``normal (B, 2)``
    the unit push direction and its left normal; ``grip_rel (B, 2)`` gripper minus block;
    ``along``, ``signed_lateral``, ``lateral (B,)`` its components along the line (< 0: behind the
    block) and across it; ``approach_xy (B, 2)`` the approach point; ``travel_z``, ``push_z (B,)``
    the travel and pushing heights; ``grip_height (B,)`` the gripper above the block centre.
    """

    goal_distance: np.ndarray
    direction: np.ndarray
    normal: np.ndarray
    grip_rel: np.ndarray
    along: np.ndarray
    signed_lateral: np.ndarray
    lateral: np.ndarray
    approach_xy: np.ndarray
    travel_z: np.ndarray
    push_z: np.ndarray
    grip_height: np.ndarray


def _push_geometry(grip_pos: np.ndarray, object_pos: np.ndarray, goal: np.ndarray,
                   settings: dict[str, np.ndarray]) -> _PushGeometry:
    """The :class:`_PushGeometry` of a batch (positions ``(B, 3)``, metres)."""
    to_goal = goal[:, :2] - object_pos[:, :2]                              # (B, 2)
    goal_distance = np.linalg.norm(to_goal, axis=-1, keepdims=True)
    direction = to_goal / np.maximum(goal_distance, 1e-6)                  # unit push direction
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=-1)
    grip_rel = grip_pos[:, :2] - object_pos[:, :2]
    signed_lateral = np.sum(grip_rel * normal, axis=-1)
    return _PushGeometry(
        goal_distance=goal_distance, direction=direction, normal=normal, grip_rel=grip_rel,
        along=np.sum(grip_rel * direction, axis=-1), signed_lateral=signed_lateral,
        lateral=np.abs(signed_lateral),
        approach_xy=object_pos[:, :2] - direction * settings["approach_offset"][:, None],
        travel_z=object_pos[:, 2] + settings["lift_height"],
        push_z=object_pos[:, 2] + settings["push_height"],
        grip_height=grip_pos[:, 2] - object_pos[:, 2])


def _phases(grip_pos: np.ndarray, geometry: _PushGeometry, settings: dict[str, np.ndarray]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(pushing, near_approach, lifting)``, each ``(B,)`` bool: low and aligned behind the block;
    within 1.2 cm of the approach point; not those, near the block and below travel height."""
    low = geometry.grip_height < 0.02                          # below the block's top face (0.025)
    behind = geometry.along < -0.02
    aligned = behind & (geometry.lateral < settings["lateral_tolerance"])
    pushing = low & aligned
    near_approach = np.linalg.norm(grip_pos[:, :2] - geometry.approach_xy, axis=-1) < 0.012
    near_block = np.linalg.norm(geometry.grip_rel, axis=-1) < 0.1
    lifting = ~pushing & ~near_approach & near_block & (grip_pos[:, 2] < geometry.travel_z - 0.015)
    return pushing, near_approach, lifting


def _target(grip_pos: np.ndarray, object_pos: np.ndarray, geometry: _PushGeometry, pushing: np.ndarray,
            near_approach: np.ndarray, lifting: np.ndarray, settings: dict[str, np.ndarray]) -> np.ndarray:
    """The point ``(B, 3)`` (metres) each gripper heads for in its phase (travel by default)."""
    target = np.empty_like(grip_pos)
    # travel (default): to the approach point at travel height
    target[:, :2] = geometry.approach_xy
    target[:, 2] = geometry.travel_z
    # descend: over the approach point, go down to pushing height
    target[near_approach, 2] = geometry.push_z[near_approach]
    # lift: straight up first, so the gripper never sweeps through the block
    target[lifting, :2] = grip_pos[lifting, :2]
    # push: track the contact point behind the block, led along the line (the lead sets the
    # speed), and aim past the line by `steering` x the lateral offset: a block pushed off-centre
    # drifts sideways, and over-correcting turns it back toward the goal
    lead = np.minimum(geometry.goal_distance, settings["push_lead"][:, None])
    push_target_xy = (object_pos[:, :2] + geometry.direction * (lead - _CONTACT_OFFSET_M)
                      - geometry.normal * (settings["steering"] * geometry.signed_lateral)[:, None])
    target[pushing, :2] = push_target_xy[pushing]
    target[pushing, 2] = geometry.push_z[pushing]
    return target


def _actions_toward(target: np.ndarray, grip_pos: np.ndarray, goal_distance: np.ndarray,
                    pushing: np.ndarray, settings: dict[str, np.ndarray]) -> np.ndarray:
    """The P controller's actions ``(B, 3)`` toward ``target``: ``gain x error`` clipped to
    [-1, 1], capped in norm at ``max_push_speed`` while pushing, and zero once the block has
    arrived (``goal_distance (B, 1)``)."""
    actions = np.clip(settings["gain"][:, None] * (target - grip_pos), -1.0, 1.0)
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
        self._stacked = stack_settings([self.settings])

    def act(self, obs_dict: dict) -> np.ndarray:
        obs = policy_observation(obs_dict)
        if obs.shape != (OBS_DIM,):
            raise ValueError(f"ScriptedExpert.act takes one env's observation dict, got {obs.shape}")
        action = np.zeros(ENV_ACTION_DIM)
        action[:3] = expert_actions(obs[None, 0:3], obs[None, 3:6], obs[None, 25:28], self._stacked)[0]
        return action
