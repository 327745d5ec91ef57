"""One function per table/figure set: which computations, with which settings, written where.

``python -m latentpi_lite reproduce`` calls these; the notebooks call the same package functions
cell by cell. Every function writes through :func:`latentpi_lite.provenance.save_figure` (atomic,
with provenance beside each file) and returns the paths it wrote.
"""

from __future__ import annotations

import time

import numpy as np

from latentpi_lite import provenance
from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.core import control


#: Grid sizes per profile: the Bode plot's frequency points and the ``K_I`` values of the stability map.
GRIDS = {"quick": {"n_frequencies": 200, "n_ki_values": 21}, "full": {"n_frequencies": 1000, "n_ki_values": 161}}


def notebook01_figures(profile: str, command: str | None = None, n_jobs: int | None = None) -> StageOutput:
    """Regenerate every ``01_*.png`` of notebook 01 (P <=> linear head, latent PI loops); no sweep (``n_jobs`` unused).

    The settings are the notebook's: a unit-gain integrator plant and a first-order lag (pole
    0.8), ``K_P = 0.5``, ``K_I = 0.05``, windows 1..20, leak 0.9 (DC-equivalent to ``W = 10``).
    Quick mode only coarsens the ``K_I`` grid and the Bode frequency grid (:data:`GRIDS`). Runs in seconds.
    """
    if profile not in GRIDS:
        raise ValueError(f"profile must be one of {tuple(GRIDS)}, got {profile!r}")
    grid = GRIDS[profile]
    plants = [control.LatentPlant("integrator", gain=1.0), control.LatentPlant("lag", gain=1.0, pole=0.8)]
    kp, ki = 0.5, 0.05
    windows = (1, 2, 5, 10, 20)
    leak = 0.9
    figures = {
        "01_linear_vs_p.png": lambda: control.plot_linear_vs_p(
            weight=[[1.0], [0.5]], bias_in_range=[-0.5, -0.25], bias_off_range=[-0.5, 0.5]),
        "01_integrator_bode.png": lambda: control.plot_integrator_bode(
            windows=(2, 5, 10), leak=leak, n_points=grid["n_frequencies"]),
        "01_step_responses.png": lambda: control.plot_step_responses(
            plants,
            [control.LatentController(kp),
             control.LatentController(kp, ki, "window", window=3),
             control.LatentController(kp, ki, "window", window=10),
             control.LatentController(kp, ki, "leaky", leak=leak),
             control.LatentController(kp, ki, "true")],
            steps=120, disturbance_at=60, disturbance=0.5),
        "01_stability.png": lambda: control.plot_stability(
            plants, kp, np.linspace(0.0, 0.4, grid["n_ki_values"]), windows=windows),
        "01_steady_state.png": lambda: control.plot_steady_state(
            plants, kp, ki, windows=windows, steps=800, ramp_rate=0.01, ramp_window=10),
        "01_skill_switch.png": lambda: control.plot_skill_switch(
            plants[0], control.LatentController(kp, ki, "window", window=10),
            goal_table=[[1.0, -0.5], [-0.5, 1.0]], skill_labels=np.repeat([0, 1], [40, 60])),
    }
    written = []
    for name, make_figure in figures.items():
        started = time.perf_counter()
        figure = make_figure()
        written.append(provenance.save_figure(
            figure, name, command=command, wall_time_s=time.perf_counter() - started))
    return StageOutput(written)
