"""Notebook 02's figures of the point-mass task (:mod:`latentpi_lite.tasks.synthetic`). Each function
returns a matplotlib ``Figure``; :func:`latentpi_lite.experiments.teaching.notebook02.notebook02_figures`
saves them."""

from __future__ import annotations

import numpy as np

from latentpi_lite.tasks.synthetic import PointMassTask, Rollouts

_SKILL_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
#: Line colours of the closed loops and training curves (the paper's Fig. 2: PI blue, P orange).
_LOOP_COLOURS = {"expert": "black", "expert, K_I = 0": "0.55", "p": "tab:orange", "pi": "tab:blue"}
_HEAD_LABELS = {"p": "latent P", "pi": "latent PI"}


def plot_training_curves(histories: dict):
    """The negative ELBO per demonstrated step, train and validation, of each model:
    ``{head: TrainHistory}``. Unit: nats per valid time step (a log density of raw observations and
    actions, so it can fall below 0); a dot marks the kept (best validation) epoch."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    for head, history in histories.items():
        colour, label = _LOOP_COLOURS.get(head, "tab:purple"), _HEAD_LABELS.get(head, head)
        ax.plot(history.train_loss, color=colour, linewidth=1.2, label=f"{label}, train")
        ax.plot(history.val_loss, color=colour, linewidth=0.8, linestyle="--", alpha=0.8,
                label=f"{label}, validation")
        ax.plot(history.best_epoch, history.best_val_loss, "o", color=colour, markeredgecolor="black",
                zorder=5, label=f"{label}, kept epoch {history.best_epoch}: {history.best_val_loss:.2f}")
    ax.axhline(0.0, color="black", linewidth=0.5)
    ax.set(xlabel="epoch", ylabel="-ELBO (nats per demonstrated step)",
           title="training curves (lower is better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncols=2, loc="upper right")
    return fig


def plot_segmentation(true_skills: np.ndarray, predicted: dict, mask: np.ndarray, accuracy: dict,
                      chance: float | None = None, n_episodes: int = 6):
    """Label strips for the first ``n_episodes`` episodes: the true skill and each model's (matched)
    posterior argmax, a cross where it differs from the truth.

    ``true_skills, mask (N, T)``; ``predicted {head: (N, T)}`` already mapped onto true labels;
    ``accuracy {head: float}`` the matched accuracy over all ``N`` episodes; ``chance`` the
    shuffled-label accuracy, if given.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n_skills = int(true_skills.max()) + 1
    n_episodes = min(int(n_episodes), len(true_skills))
    rows = ["true", *(f"{_HEAD_LABELS.get(head, head)} ({100 * accuracy[head]:.0f} %)" for head in predicted)]
    fig, axes = plt.subplots(n_episodes, 1, figsize=(7.5, 0.3 * len(rows) * n_episodes + 1.4), sharex=True,
                             layout="constrained")
    cmap = ListedColormap(["white", *_SKILL_COLOURS[:n_skills]])
    for episode, ax in zip(range(n_episodes), np.atleast_1d(axes)):
        valid = mask[episode]
        strips = np.stack([true_skills[episode], *(p[episode] for p in predicted.values())])
        ax.imshow(np.where(valid[None], strips + 1, 0), aspect="auto", cmap=cmap, vmin=0, vmax=cmap.N - 1,
                  interpolation="nearest")
        wrong_row, wrong_step = np.nonzero((strips[1:] != strips[0]) & valid[None])
        ax.plot(wrong_step, wrong_row + 1, "x", color="black", markersize=5)
        ax.set_yticks(range(len(rows)), rows, fontsize=7)
        ax.set_ylabel(f"ep. {episode}", fontsize=7, rotation=0, ha="right", va="center")
    np.atleast_1d(axes)[-1].set_xlabel("time step")
    handles = [Patch(facecolor=_SKILL_COLOURS[k], label=f"skill {k}") for k in range(n_skills)]
    handles += [Patch(facecolor="white", edgecolor="0.6", label="after the episode's end"),
                Line2D([], [], marker="x", color="black", linestyle="none", label="label differs from the true one")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=7, frameon=False)
    scores = ", ".join(f"{_HEAD_LABELS.get(head, head)} {100 * value:.0f} %" for head, value in accuracy.items())
    fig.suptitle(f"segmentation: true skill vs matched posterior argmax\n"
                 f"accuracy over all {len(true_skills)} demonstrations: {scores}"
                 + ("" if chance is None else f" (chance {100 * chance:.0f} %)"), fontsize=9)
    return fig


def plot_goals(task: PointMassTask, demos: Rollouts, recovered: dict, n_episodes: int = 30):
    """The first ``n_episodes`` demonstrations coloured by true skill, the true goals (stars, drawn
    on top) and each model's decoded goals, joined to the true goal they were matched to.

    ``recovered {head: (n_true_skills, 2)}``, row k the goal matched to true skill k.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    for episode in range(min(len(demos.obs), int(n_episodes))):
        valid = demos.mask[episode]
        ax.scatter(*demos.positions[episode, valid].T, s=4, alpha=0.35, zorder=1, linewidths=0,
                   c=[_SKILL_COLOURS[k] for k in demos.skills[episode, valid]])
    for boundary in task.boundaries:
        ax.axvline(boundary, color="grey", linewidth=0.8, linestyle=":", zorder=0)
    handles = [Line2D([], [], marker="*", markersize=16, color="0.6", markeredgecolor="black", linestyle="none",
                      label="true goals")]
    for head, goals, marker in zip(recovered, recovered.values(), "oXsD^v"):
        for k, goal in enumerate(goals):
            ax.plot(*np.c_[task.goals[k], goal], color=_SKILL_COLOURS[k], linewidth=1, zorder=2)
            ax.scatter(*goal, marker=marker, s=90, facecolor="white", edgecolor=_SKILL_COLOURS[k], linewidth=2,
                       zorder=3)
        handles.append(Line2D([], [], marker=marker, markersize=9, markerfacecolor="white", markeredgecolor="0.3",
                              markeredgewidth=2, linestyle="none", label=f"{_HEAD_LABELS.get(head, head)}: decoded"))
    for k, goal in enumerate(task.goals):
        ax.scatter(*goal, marker="*", s=420, color=_SKILL_COLOURS[k], edgecolor="black", linewidth=1.2, zorder=4)
    edges = [-np.inf, *task.boundaries, np.inf]
    points = np.concatenate([demos.positions[demos.mask], task.goals, *recovered.values()])
    low, high = points.min(0) - 0.3, points.max(0) + 0.3
    low[1], high[1] = min(low[1], -1.6), max(high[1], 1.6)
    for k in range(len(task.goals)):
        centre = np.clip(np.mean(np.clip(edges[k:k + 2], low[0], high[0])), low[0], high[0])
        ax.text(centre, high[1] - 0.1, f"skill {k} active", ha="center", va="top", fontsize=8,
                color=_SKILL_COLOURS[k])
    ax.set(xlim=(low[0], high[0]), ylim=(low[1], high[1]), aspect="equal", xlabel="x[0] (position units)",
           ylabel="x[1] (position units)",
           title="goals: true (stars) and decoded from G, each joined to the true goal it was matched to\n"
                 "(colour = skill; dots: demonstrated positions)")
    ax.title.set_fontsize(9)
    ax.legend(handles=handles, fontsize=8, loc="lower left")
    return fig


def plot_offsets(task: PointMassTask, runs: dict, goal: np.ndarray, final_offsets: dict | None = None):
    """Distance to ``goal`` over time of each controller's rollouts (``{name: Rollouts}``; mean and
    10-90 % band), with the two closed-form rest offsets of skill 2 under the largest disturbance:
    ``|d| / k_P`` and ``|d| / (k_P + W k_I)``. ``final_offsets {name: (N,)}``, if given, go into
    the legend."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    k_p, k_i, size = task.gain_p[2], task.gain_i[2], task.disturbance_max
    for value, text, side in ((size / k_p, "|d| / k_P", "bottom"),
                              (size / (k_p + task.window * k_i), "|d| / (k_P + W k_I)", "top")):
        ax.axhline(value, color="0.3", linestyle=":", linewidth=1)
        ax.text(0.99, value, f" {text} = {value:.2f} ", transform=ax.get_yaxis_transform(), ha="right",
                va=side, fontsize=8, color="0.3")
    for name, run in runs.items():
        colour = _LOOP_COLOURS.get(name, "tab:purple")
        label = _HEAD_LABELS.get(name, name)
        if final_offsets is not None:
            label += f" (final {final_offsets[name].mean():.3f})"
        distance = np.linalg.norm(run.positions - np.asarray(goal, dtype=float), axis=-1)   # (N, T)
        ax.plot(distance.mean(0), color=colour, label=label,
                linestyle="--" if name == "expert, K_I = 0" else "-")
        ax.fill_between(np.arange(distance.shape[1]), *np.percentile(distance, [10, 90], axis=0),
                        color=colour, alpha=0.15, linewidth=0)
    ax.set_yscale("log")
    ticks = [0.1, 0.2, 0.3, 0.5, 1, 2, 5]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(lambda value, _: f"{value:g}")
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set(xlabel="time step", ylabel="distance to skill 2's goal (position units)",
           title=f"closed loop under a constant disturbance |d| = {size:g}")
    ax.grid(alpha=0.3, which="major")
    ax.legend(fontsize=8, loc="upper right", bbox_to_anchor=(1.0, 0.9))
    return fig
