"""FetchPush pictures and statistics for notebooks 03 and 04, and the noise-curves plot.

:func:`demonstration_statistics`, :func:`plot_demonstration_paths` and
:func:`plot_demonstration_actions` describe the expert demonstrations (notebook 03);
:class:`RandomPolicy` is the floor a trained policy must beat (notebook 04), and
:func:`random_policy_curve` its success on the test episodes; :func:`plot_noise_curves` draws the
success-vs-noise curves that :func:`latentpi_lite.experiments.fetchpush.tables.noise_curves`
collects, with the random policy's line (the ``table_2b`` stage writes it as
``fetchpush_noise_curves.png``). Matplotlib is imported where a figure is drawn.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from latentpi_lite.experiments import methods
from latentpi_lite import validate
from latentpi_lite.tasks.fetchpush import (
    demonstrations as fetchpush_demos, env as fetchpush_env, evaluation as fetchpush_eval
)


def random_policy_curve(noise_levels, n_episodes: int, n_seeds: int) -> dict[str, np.ndarray]:
    """:class:`RandomPolicy` (seeds ``0 .. n_seeds - 1``) on the test episodes:
    ``{"levels": (L,), "success": (n_seeds, L)}``. It never reads its observation, so observation
    noise cannot change its outcome: each seed is rolled out once, clean, and its success holds at
    every level."""
    levels = fetchpush_eval.check_noise_levels(noise_levels)
    success = [fetchpush_eval.evaluate(RandomPolicy(seed), n_episodes, fetchpush_env.DEFAULT_TEST_SEED).success_percent
               for seed in range(int(n_seeds))]
    return {"levels": levels, "success": np.repeat(np.array(success)[:, None], len(levels), axis=1)}


def plot_noise_curves(curves: dict[str, dict[str, np.ndarray]], random_policy: dict[str, np.ndarray] | None = None):
    """Two panels: the four methods (Table Ib's C, 100 % data), and latent PI at every C; mean over
    seeds with a band of one std; ``random_policy`` (:func:`random_policy_curve`), if given, as a
    dashed grey line on both. Levels in units of each noised channel's training std. Returns the
    matplotlib figure."""
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    pi_label = f"{methods.LABELS['latent_pi']} (C={methods.METHODS['latent_pi'].reported_n_skills})"
    panels = [[label for label in curves if "PI" not in label or label == pi_label],
              sorted((label for label in curves if label.startswith("latent PI")),
                     key=lambda label: int(label.split("C=")[1].rstrip(")")))]
    titles = ["methods at 100 % of the data (Table Ib's C)", "latent PI: number of skills C"]
    for axis, labels, title in zip(axes, panels, titles):
        for label in labels:
            levels, success = curves[label]["levels"], curves[label]["success"]
            mean = success.mean(axis=0)
            std = success.std(axis=0, ddof=1) if len(success) > 1 else np.zeros_like(mean)
            axis.plot(levels, mean, marker="o", label=label)
            axis.fill_between(levels, mean - std, mean + std, alpha=0.15)
        if random_policy is not None:
            axis.plot(random_policy["levels"], random_policy["success"].mean(axis=0), "--", color="0.5",
                      label="random policy")
        axis.set_title(title)
        axis.set_xlabel("observation noise std (x each noised channel's training std)")
        axis.grid(alpha=0.3)
        axis.legend()
    axes[0].set_ylabel("success rate (%)")
    axes[0].set_ylim(-2, 102)
    figure.suptitle("FetchPush: success vs observation noise (mean ± std over seeds)")
    figure.tight_layout()
    return figure


# --------------------------------------------------------------------------------------------
# Notebooks 03 and 04: dataset statistics, trajectory plots, a random baseline
# --------------------------------------------------------------------------------------------

class RandomPolicy:
    """Uniform random displacements in ``[-1, 1]^3`` from a seeded generator: the floor a trained
    policy must beat (it still succeeds on episodes whose block starts near the goal or is knocked
    there). Same seed and same calls -> same actions."""

    def __init__(self, seed: int = 0):
        if not validate.is_int(seed) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.rng = np.random.default_rng(int(seed))

    def reset(self, batch_size: int) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=(len(obs), fetchpush_env.ACTION_DIM))


def demonstration_statistics(demos: fetchpush_demos.Demonstrations) -> dict[str, Any]:
    """What the demonstrations hold, for notebook 03 and for choosing the model settings.

    ``obs_std (28,)``: per-dim std (raw units) -- a few dims are nearly constant (the goal's and the
    block's height, the blocked fingers), which is why models floor the normaliser's std;
    ``hold_share``: fraction of steps whose action is exactly 0 (the expert holds once the block
    is within 1.5 cm of the goal) -- why the skills' action std needs a floor (else a mixture
    explains those steps with a needle-sharp "hold" skill and picks it everywhere);
    ``saturated_share``: fraction of steps with some ``|action| = 1`` (the env's clip).
    """
    obs, actions = demos.padded()
    hold = np.all(actions == 0.0, axis=-1)                                       # (E, 50)
    first_hold = np.where(hold.any(axis=1), hold.argmax(axis=1), fetchpush_env.EPISODE_STEPS)
    final = obs[:, -1]
    return {
        "n_episodes": demos.n_episodes,
        "n_steps": int(obs.shape[0] * obs.shape[1]),
        "n_rejected": int(len(demos.rejected_seeds)),
        "obs_std": demos.observations.std(axis=0),
        "action_mean": demos.actions.mean(axis=0),
        "action_std": demos.actions.std(axis=0),
        "hold_share": float(hold.mean()),
        "saturated_share": float(np.mean(np.any(np.abs(actions) >= 1.0 - 1e-6, axis=-1))),
        "first_hold_step_median": float(np.median(first_hold)),
        "initial_goal_distance_m": np.linalg.norm(obs[:, 0, 3:5] - obs[:, 0, 25:27], axis=-1),
        "final_goal_distance_m": np.linalg.norm(final[:, 3:6] - final[:, 25:28], axis=-1),
    }


def plot_demonstration_paths(demos: fetchpush_demos.Demonstrations, n_episodes: int = 8):
    """Top view (x, y) and height (z vs step) of the gripper and block paths of the first
    ``n_episodes`` demonstrations, with each goal and the 5 cm success circle."""
    import matplotlib.pyplot as plt

    obs, _ = demos.padded()
    n_episodes = min(int(n_episodes), demos.n_episodes)
    figure, (top, side) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1.2, 1]})
    colours = plt.cm.tab10(np.arange(n_episodes) % 10)
    for e in range(n_episodes):
        grip, block, goal = obs[e, :, 0:3], obs[e, :, 3:6], obs[e, 0, 25:28]
        top.plot(grip[:, 0], grip[:, 1], "--", color=colours[e], lw=1)
        top.plot(block[:, 0], block[:, 1], "-", color=colours[e], lw=2.5)
        top.plot(*block[0, :2], "s", color=colours[e])
        top.plot(*goal[:2], "*", color=colours[e], ms=14, mec="k")
        top.add_patch(plt.Circle(goal[:2], fetchpush_env.SUCCESS_DISTANCE_M, fill=False, color=colours[e], ls=":"))
        side.plot(grip[:, 2] - block[:, 2], color=colours[e], lw=1)
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view: gripper (dashed), block (solid, square = start), goal (star, 5 cm circle)")
    side.axhline(0.0, color="k", lw=0.5)
    side.set_xlabel("step")
    side.set_ylabel("gripper height above the block centre (m)")
    side.set_title("lift, travel, descend, push")
    figure.tight_layout()
    return figure


def plot_demonstration_actions(demos: fetchpush_demos.Demonstrations, n_episodes: int = 8):
    """The actions of the first ``n_episodes`` demonstrations over time, and their histogram."""
    import matplotlib.pyplot as plt

    _, actions = demos.padded()
    n_episodes = min(int(n_episodes), demos.n_episodes)
    figure, axes = plt.subplots(1, 4, figsize=(15, 3.5))
    for k, name in enumerate(("dx", "dy", "dz")):
        for e in range(n_episodes):
            axes[k].plot(actions[e, :, k], lw=1)
        axes[k].set_title(f"action {name} ([-1, 1] = +-5 cm per step)")
        axes[k].set_xlabel("step")
    axes[3].hist(demos.actions, bins=41, range=(-1.0, 1.0), label=["dx", "dy", "dz"], histtype="step")
    axes[3].set_yscale("log")
    axes[3].set_title("all steps (the spike at 0: holding)")
    axes[3].legend()
    figure.tight_layout()
    return figure
