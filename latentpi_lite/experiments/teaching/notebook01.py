"""Notebook 01 and the ``reproduce`` stage ``notebook01``: the P-to-PI algebra and the latent PI loops.

The settings are the notebook's: a unit-gain integrator plant and a first-order lag (pole 0.8),
``K_P = 0.5``, ``K_I = 0.05``, windows 1..20, leak 0.9 (DC-equivalent to ``W = 10``). One function
per figure; the notebook calls them cell by cell (with its checks beside them) and
:func:`notebook01_figures` calls them all, so both draw the same pictures. Runs in seconds.
"""

from __future__ import annotations

import time

import numpy as np

from latentpi_lite.context import RunContext
from latentpi_lite.core import control_stability
from latentpi_lite.core.control_loops import LatentController, LatentPlant
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.experiments.teaching import control_plots

KP, KI = 0.5, 0.05                 # the loops' proportional and integral gains (per step)
WINDOWS = (1, 2, 5, 10, 20)        # integral windows W compared
LEAK = 0.9                         # the leaky integrator's lambda (DC-equivalent to W = 10)
STEP_WINDOW = 60                   # steps of the goal step before the disturbance arrives (figure and table)
#: Grid sizes per profile: the Bode plot's frequency points, the ``K_I`` values of the stability
#: curves (log-spaced) and of the pole map (linear).
GRIDS = {"quick": {"n_frequencies": 200, "n_ki_values": 81, "n_pole_ki_values": 26},
         "full": {"n_frequencies": 1000, "n_ki_values": 401, "n_pole_ki_values": 101}}


def plants() -> list[LatentPlant]:
    """The two latent plants: a unit-gain integrator and a first-order lag with pole 0.8."""
    return [LatentPlant("integrator", gain=1.0), LatentPlant("lag", gain=1.0, pole=0.8)]


def step_controllers() -> list[LatentController]:
    """The controllers of the step-response figure: P, window PI (W = 3, 10), leaky PI, true PI."""
    return [LatentController(KP),
            LatentController(KP, KI, "window", window=3),
            LatentController(KP, KI, "window", window=10),
            LatentController(KP, KI, "leaky", leak=LEAK),
            LatentController(KP, KI, "true")]


def ki_values(grid: dict[str, int]) -> np.ndarray:
    """The ``K_I`` grid of the stability curves: log-spaced from 1e-3 to 30, past every limit of
    the two plants (the lag's true-integral limit is 17)."""
    return np.geomspace(1e-3, 30.0, grid["n_ki_values"])


def pole_ki_values(grid: dict[str, int]) -> np.ndarray:
    """The ``K_I`` grid of the pole map (W = 5, integrator plant), 0 .. 0.5: its poles leave the
    unit circle at ``K_I = 0.406``."""
    return np.linspace(0.0, 0.5, grid["n_pole_ki_values"])


def step_table(steps: int = STEP_WINDOW) -> list[dict]:
    """The numbers behind ``01_step_responses.png``'s goal step, one row per plant and controller:
    ``{"plant", "controller", "final", "overshoot", "settling_step"}``
    (:func:`~latentpi_lite.core.control_stability.step_metrics`, 2 % band; ``settling_step`` None:
    not settled within ``steps``)."""
    rows = []
    for plant in plants():
        for controller in step_controllers():
            metrics = control_stability.step_metrics(plant, controller, steps)
            rows.append({"plant": plant.kind, "controller": controller.label, "final": metrics.final,
                         "overshoot": metrics.overshoot, "settling_step": metrics.settling_step})
    return rows


def stability_limits(windows=WINDOWS) -> dict[str, dict[object, float]]:
    """``{plant kind: {W or "true": the largest stable K_I}}`` at ``K_P = KP``
    (:func:`~latentpi_lite.core.control_stability.ki_stability_limit`, the Jury test)."""
    limits = {}
    for plant in plants():
        row = {window: control_stability.ki_stability_limit(plant, LatentController(KP, KI, "window",
                                                                                    window=window))
               for window in windows}
        row["true"] = control_stability.ki_stability_limit(plant, LatentController(KP, KI, "true"))
        limits[plant.kind] = row
    return limits


def linear_vs_p_figure(grid: dict[str, int]):
    """``01_linear_vs_p.png``: a linear head ``u = M z + b`` as a P controller, with a bias in and off range(M)."""
    return control_plots.plot_linear_vs_p(weight=[[1.0], [0.5]], bias_in_range=[-0.5, -0.25],
                                          bias_off_range=[-0.5, 0.5])


def integrator_bode_figure(grid: dict[str, int]):
    """``01_integrator_bode.png``: the window integrators' (W = 2, 5, 10) and the leaky one's Bode plots."""
    return control_plots.plot_integrator_bode(windows=(2, 5, 10), leak=LEAK, n_points=grid["n_frequencies"])


def step_responses_figure(grid: dict[str, int]):
    """``01_step_responses.png``: step and load-disturbance responses on both plants."""
    return control_plots.plot_step_responses(plants(), step_controllers(), steps=2 * STEP_WINDOW,
                                             disturbance_at=STEP_WINDOW, disturbance=0.5)


def stability_figure(grid: dict[str, int]):
    """``01_stability.png``: the W = 5 loop's poles, and the spectral radius against ``K_I`` per window."""
    return control_plots.plot_stability(plants(), KP, ki_values(grid), windows=WINDOWS, pole_window=5,
                                        pole_ki_values=pole_ki_values(grid))


def steady_state_figure(grid: dict[str, int]):
    """``01_steady_state.png``: constant-disturbance offsets and ramp tracking per window."""
    return control_plots.plot_steady_state(plants(), KP, KI, windows=WINDOWS, steps=800, ramp_rate=0.01,
                                           ramp_window=10, ramp_steps=150)


def skill_switch_figure(grid: dict[str, int]):
    """``01_skill_switch.png``: two skills in sequence, with and without the integrator reset."""
    return control_plots.plot_skill_switch(plants()[0], LatentController(KP, KI, "window", window=10),
                                           goal_table=[[1.0, -0.5], [-0.5, 1.0]],
                                           skill_labels=np.repeat([0, 1], [40, 60]))


#: File name -> the function drawing it, in the notebook's order.
FIGURES = {"01_linear_vs_p.png": linear_vs_p_figure, "01_integrator_bode.png": integrator_bode_figure,
           "01_step_responses.png": step_responses_figure, "01_stability.png": stability_figure,
           "01_steady_state.png": steady_state_figure, "01_skill_switch.png": skill_switch_figure}


def write_figure(ctx: RunContext, name: str):
    """Draw figure ``name`` (one of :data:`FIGURES`) at ``ctx.profile``'s grid sizes (:data:`GRIDS`)
    and write it into ``ctx.figures_dir`` with provenance: the one writer of each ``01_*.png``
    (the stage and the notebook call it). Returns ``(figure, path)``."""
    if ctx.profile not in GRIDS:
        raise ValueError(f"profile must be one of {tuple(GRIDS)}, got {ctx.profile!r}")
    if name not in FIGURES:
        raise ValueError(f"figure must be one of {list(FIGURES)}, got {name!r}")
    started = time.perf_counter()
    figure = FIGURES[name](GRIDS[ctx.profile])
    return figure, ctx.save_figure(figure, name, wall_time_s=time.perf_counter() - started)


def notebook01_figures(ctx: RunContext) -> StageOutput:
    """The ``reproduce`` stage: every ``01_*.png`` into ``ctx.figures_dir`` with provenance
    (:func:`write_figure`; no sweep). The profile only coarsens the ``K_I`` grids and the Bode
    frequency grid (:data:`GRIDS`)."""
    import matplotlib.pyplot as plt

    written = []
    for name in FIGURES:
        figure, path = write_figure(ctx, name)
        written.append(path)
        plt.close(figure)
    return StageOutput(written)
