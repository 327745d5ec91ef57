"""Notebook 01's figures of the latent loops. Each function returns a matplotlib ``Figure``
(not shown); :func:`latentpi_lite.experiments.teaching.notebook01.notebook01_figures` saves them."""

from __future__ import annotations

import math

import numpy as np

from latentpi_lite.core.control_algebra import p_from_linear
from latentpi_lite.core.control_loops import (LatentController, LatentPlant, characteristic_polynomial,
                                              offset_sweep, ramp_tracking_error, simulate_loop,
                                              simulate_switching_loop, spectral_radius_sweep,
                                              steady_state_offset)
from latentpi_lite.core.control_stability import ki_stability_limit


def _new_figure(width: float, height: float):
    from matplotlib.figure import Figure  # not pyplot: no global state, nothing shown twice

    return Figure(figsize=(width, height), layout="constrained")



def plot_linear_vs_p(weight, bias_in_range, bias_off_range, latent_span=(-2.0, 2.0)):
    """Actions of ``u = M z + b`` and of its P form ``K (g - z)`` along a 1-D latent, for a bias
    inside and one outside range(M). ``weight``: ``M``, ``(action_dim, 1)``. The linear head is
    drawn wide and pale, the P form dashed with markers on top, so both show where they coincide;
    the right panel's arrows are the residual ``r``."""
    weight = np.asarray(weight, dtype=float)
    if weight.ndim != 2 or weight.shape[1] != 1:
        raise ValueError(f"plot_linear_vs_p draws a 1-D latent: weight must be (action_dim, 1), got {weight.shape}")
    latents = np.linspace(*latent_span, 41)[:, None]                            # (N, 1)
    fig = _new_figure(9.0, 4.2)
    axes = fig.subplots(1, 2, sharey=True)
    for axis, bias, title in ((axes[0], bias_in_range, "b in range(M): exact"),
                              (axes[1], bias_off_range, "b not in range(M)")):
        bias = np.asarray(bias, dtype=float)
        gain, goal, residual = p_from_linear(weight, bias, return_residual=True)
        linear_action = latents @ weight.T + bias                               # (N, action_dim)
        p_action = (goal - latents) @ gain.T
        for channel in range(weight.shape[0]):
            colour = f"C{channel}"
            axis.plot(latents[:, 0], linear_action[:, channel], color=colour, lw=5, alpha=0.4, zorder=1,
                      label=f"M z + b, u[{channel}]")
            axis.plot(latents[:, 0], p_action[:, channel], "--", color=colour, lw=1.6, marker="o", ms=3.5,
                      markevery=5, zorder=3, label=f"K (g - z), u[{channel}]")
            if np.linalg.norm(residual) > 1e-9:
                at = latents[5, 0]                                               # arrow: P form -> head
                start = float((goal - at) @ gain[channel])
                axis.annotate("", xy=(at, start + residual[channel]), xytext=(at, start),
                              arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.2})
                axis.text(at + 0.06, start + residual[channel] / 2, f"r[{channel}]", color=colour,
                          fontsize=8, va="center")
        axis.axvline(goal[0], color="black", lw=1, ls=":", zorder=2, label="goal g = -M^+ b")
        axis.axhline(0.0, color="grey", lw=0.6, zorder=0)
        axis.set_title(f"{title}\n|residual r| = {np.linalg.norm(residual):.3g}")
        axis.set_xlabel("latent z")
    axes[0].set_ylabel("action u")
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=8)
    return fig


def plot_integrator_bode(windows=(2, 5, 10), leak: float = 0.9, n_points: int = 400):
    """Bode plot (``control.frequency_response``) of the scaled integral terms ``S(q)``: the window
    sums ``W F_W``, the leaky sum and the true integral, up to the Nyquist frequency pi rad/step."""
    import control as ct

    frequencies = np.logspace(-3, np.log10(np.pi), n_points)
    fig = _new_figure(8.0, 5.0)
    magnitude_axis, phase_axis = fig.subplots(2, 1, sharex=True)
    terms = {f"window sum W={window}": LatentController(0.0, 1.0, "window", window=window) for window in windows}
    terms[f"leaky sum lambda={leak:g}"] = LatentController(0.0, 1.0, "leaky", leak=leak)
    terms["true integral"] = LatentController(0.0, 1.0, "true")
    for name, term in terms.items():
        response = ct.frequency_response(term.integral_tf(), frequencies)
        magnitude = np.maximum(np.abs(response.complex).reshape(-1), 1e-6)   # FIR notches are exact zeros
        magnitude_axis.semilogx(frequencies, 20 * np.log10(magnitude), label=name)
        phase_axis.semilogx(frequencies, np.degrees(np.angle(response.complex.reshape(-1))))
    magnitude_axis.set_ylabel("|S| (dB)")
    magnitude_axis.set_ylim(-40, 65)
    magnitude_axis.legend(fontsize=8)
    magnitude_axis.set_title("integral terms: DC gain W (window), 1/(1-lambda) (leaky), inf (true)")
    phase_axis.set_ylabel("phase (deg)")
    phase_axis.set_xlabel("frequency (rad/step)")
    return fig


def _controller_styles(controllers) -> list[dict]:
    """Line styles that keep coinciding responses visible: each later line thinner and on top of
    the earlier ones, the kind of integral told by the dash (P solid black, window solid, leaky
    dash-dot, true dashed)."""
    dashes = {"none": "-", "window": "-", "leaky": "-.", "true": "--"}
    styles = []
    for index, controller in enumerate(controllers):
        style = {"ls": dashes[controller.integrator], "lw": max(1.2, 3.4 - 0.5 * index), "zorder": 2 + index,
                 "color": "black" if controller.integrator == "none" else f"C{index}"}
        styles.append(style)
    return styles


def plot_step_responses(plants, controllers, steps: int = 120, disturbance_at: int = 60,
                        disturbance: float = 0.5):
    """Latent ``z_t`` for a unit goal step at ``t = 0`` and an input-disturbance step at
    ``disturbance_at``, one panel per plant, one line per controller; one legend below."""
    fig = _new_figure(11.0, 4.6)
    axes = np.atleast_1d(fig.subplots(1, len(plants)))
    disturbance_signal = np.where(np.arange(steps) >= disturbance_at, disturbance, 0.0)
    for axis, plant in zip(axes, plants):
        for controller, style in zip(controllers, _controller_styles(controllers)):
            response = simulate_loop(plant, controller, steps, goal=1.0, disturbance=disturbance_signal)
            axis.plot(response.time, response.latent, label=controller.label, **style)
        axis.axhline(1.0, color="grey", lw=1, ls=":", zorder=1, label="goal g = 1")
        axis.axvspan(disturbance_at, steps - 1, color="grey", alpha=0.08, lw=0,
                     label=f"input disturbance d = {disturbance:g} (from t = {disturbance_at})")
        axis.set_title(plant.label)
        axis.set_xlabel("step t")
        axis.set_xlim(0, steps - 1)
    axes[0].set_ylabel("latent z")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8)
    return fig


def plot_stability(plants, kp: float, ki_values, windows=(1, 2, 5, 10, 20), pole_window: int = 5,
                   pole_ki_values=None, zoom=(0.85, 1.02)):
    """Where the loops stop being stable as ``K_I`` grows.

    Left: the closed-loop poles of the first plant's window-PI loop (``W = pole_window``) for
    ``K_I`` in ``pole_ki_values`` (default ``ki_values``), on the unit circle. Right, one column per
    plant: the spectral radius against ``K_I`` (log axis when every ``K_I > 0``) for each window and
    the true integral, each line's stability limit (:func:`ki_stability_limit`) marked on
    ``rho = 1`` and given in the legend; below it the same curves zoomed to ``zoom`` around 1.
    """
    ki_values = np.asarray(ki_values, dtype=float)
    pole_ki_values = ki_values if pole_ki_values is None else np.asarray(pole_ki_values, dtype=float)
    log_axis = bool(np.all(ki_values > 0))
    fig = _new_figure(4.6 + 4.4 * len(plants), 8.0)
    grid = fig.add_gridspec(2, 1 + len(plants))
    _plot_poles(fig, fig.add_subplot(grid[:, 0]), plants[0], kp, pole_window, pole_ki_values)
    for column, plant in enumerate(plants, start=1):
        _plot_radius_column(fig.add_subplot(grid[0, column]), fig.add_subplot(grid[1, column]), plant, kp,
                            ki_values, list(windows) + [None], log_axis, zoom)
    return fig


def _plot_poles(fig, pole_axis, plant, kp: float, pole_window: int, pole_ki_values) -> None:
    """The left panel of :func:`plot_stability`: the window-PI loop's closed-loop poles for each
    ``K_I`` of ``pole_ki_values`` (colour), on the unit circle, with the P loop's pole and the limit."""
    angle = np.linspace(0, 2 * np.pi, 200)
    pole_axis.plot(np.cos(angle), np.sin(angle), color="black", lw=0.8)
    poles = [np.roots(characteristic_polynomial(plant, LatentController(kp, float(ki), "window",
                                                                       window=pole_window)))
             for ki in pole_ki_values]              # K_I = 0 has fewer poles (no integrator)
    pole_ki = np.concatenate([np.full(p.size, ki) for p, ki in zip(poles, pole_ki_values)])
    poles = np.concatenate(poles)
    colours = pole_axis.scatter(poles.real, poles.imag, s=7, cmap="viridis", c=pole_ki, zorder=2)
    a, b = plant.difference_equation()
    pole_axis.plot([0.0], [0.0], "kx", ms=9, mew=1.5, zorder=3,
                   label=f"K_I -> 0: the window's {pole_window - 1} poles at 0")
    pole_axis.plot([a - b * kp], [0.0], "k+", ms=11, mew=1.5, zorder=3,
                   label=f"K_I = 0: the P loop's pole a - b K_P = {a - b * kp:g}")
    limit = ki_stability_limit(plant, LatentController(kp, 0.1, "window", window=pole_window))
    fig.colorbar(colours, ax=pole_axis, location="bottom", shrink=0.8,
                 label=f"K_I (poles leave the circle at K_I = {limit:.3g})")
    pole_axis.set_xlim(-1.25, 1.25)
    pole_axis.set_ylim(-1.25, 1.25)
    pole_axis.set_aspect("equal")
    pole_axis.set_xlabel("Re q")
    pole_axis.set_ylabel("Im q")
    pole_axis.legend(fontsize=7.5, loc="lower center", bbox_to_anchor=(0.5, 1.0))
    pole_axis.set_title(f"closed-loop poles, {plant.kind} plant,\nwindow W={pole_window}, K_P={kp:g}",
                        pad=42)


def _plot_radius_column(full_axis, zoom_axis, plant, kp: float, ki_values, sweep_windows, log_axis: bool,
                        zoom) -> None:
    """One plant's column of :func:`plot_stability`: the spectral radius against ``K_I`` for each
    window (None: the true integral), each line's stability limit marked; below, zoomed to ``zoom``."""
    radius = spectral_radius_sweep(plant, kp, ki_values, sweep_windows)
    p_only = float(np.max(np.abs(np.roots(characteristic_polynomial(plant, LatentController(kp))))))
    for row, window in enumerate(sweep_windows):
        controller = (LatentController(kp, 0.1, "true") if window is None
                      else LatentController(kp, 0.1, "window", window=window))
        limit = ki_stability_limit(plant, controller)
        name = "true integral" if window is None else f"W={window}"
        style = {"color": f"C{row}", "lw": 2.4 if window is None else 1.6,
                 "ls": "--" if window is None else "-"}
        for axis in (full_axis, zoom_axis):
            axis.plot(ki_values, radius[row], label=f"{name}: stable for K_I < {limit:.3g}", **style)
            if ki_values.min() <= limit <= ki_values.max():
                axis.plot([limit], [1.0], "o", color=f"C{row}", ms=6, mec="black", mew=0.6, zorder=5)
    for axis in (full_axis, zoom_axis):
        axis.axhline(1.0, color="black", lw=0.9, ls=":", label="rho = 1 (stability boundary)")
        axis.axhline(p_only, color="grey", lw=1.2, ls=(0, (6, 3)), label=f"P only, K_I = 0: rho = {p_only:g}")
        if log_axis:
            axis.set_xscale("log")
        axis.set_ylabel("spectral radius rho = max |pole|")
    full_axis.set_ylim(0, 1.8)
    full_axis.set_xlabel("K_I")
    full_axis.set_title(f"{plant.label}, K_P={kp:g}\n(dots: where each curve reaches rho = 1)")
    zoom_axis.set_ylim(*zoom)
    zoom_axis.set_xlabel("K_I (Eq. 6 scaling: the weight of each error in the sum)")
    zoom_axis.set_title(f"zoom near rho = 1 ({zoom[0]:g} to {zoom[1]:g})", fontsize=10)
    a, b = plant.difference_equation()
    full_axis.annotate("true integral, weak K_I: its slow pole is\n~ 1 - b K_I / (1 - a + b K_P), so rho -> 1",
                       xy=(ki_values[0], 1.0 - b * ki_values[0] / (1.0 - a + b * kp)),
                       xytext=(0.03, 0.95), textcoords="axes fraction", fontsize=7.5, va="top",
                       arrowprops={"arrowstyle": "->", "lw": 0.8})
    zoom_axis.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)


def plot_steady_state(plants, kp: float, ki: float, windows=(1, 2, 5, 10, 20), steps: int = 800,
                      ramp_rate: float = 0.01, ramp_window: int = 10, ramp_steps: int = 150):
    """Left panels: constant-disturbance offset against ``W`` (closed form line, simulation dots
    after ``steps`` steps, P and true-PI levels), one per plant. Right: tracking error for a goal
    ramp on the first plant with P, window PI and true PI over ``ramp_steps`` steps, with the
    closed-form limits dotted. Legends sit below the panels, clear of the curves."""
    fig = _new_figure(12.5, 4.8)
    axes = fig.subplots(1, len(plants) + 1)
    legend_below = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.18), "fontsize": 7, "ncol": 2}
    for axis, plant in zip(axes, plants):
        table = offset_sweep(plant, kp, ki, windows, steps)
        axis.plot(table["windows"], table["closed_form"], "-", color="C0", lw=3, alpha=0.5,
                  label="window PI, closed form")
        axis.plot(table["windows"], table["simulated"], "o", color="C0", ms=5, mec="black", mew=0.5,
                  label=f"window PI, simulated ({steps} steps)")
        axis.axhline(steady_state_offset(plant, LatentController(kp)), color="black", ls="--", label="P")
        axis.axhline(0.0, color="C4", ls="--", label="true PI")
        axis.set_title(f"{plant.label}\noffset under unit input disturbance", fontsize=10)
        axis.set_xlabel("window W")
        axis.set_ylabel("steady-state latent offset z_inf")
        axis.legend(**legend_below)
    plant = plants[0]
    time = np.arange(ramp_steps)
    controllers = (LatentController(kp), LatentController(kp, ki, "window", window=ramp_window),
                   LatentController(kp, ki, "true"))
    styles = _controller_styles(controllers)
    for style, colour in zip(styles, ("black", "C2", "C4")):   # the colours of 01_step_responses
        style["color"] = colour
    for controller, style in zip(controllers, styles):
        response = simulate_loop(plant, controller, ramp_steps, goal=ramp_rate * time)
        axes[-1].plot(time, response.goal - response.latent, label=controller.label, **style)
        limit = ramp_tracking_error(plant, controller, ramp_rate)
        if math.isfinite(limit):
            axes[-1].axhline(limit, color=style["color"], ls=":", lw=1.0, zorder=1,
                             label=f"closed-form limit {limit:.3g}")
    axes[-1].set_title(f"{plant.label}\ngoal ramp {ramp_rate:g}/step: error g - z", fontsize=10)
    axes[-1].set_xlabel("step t")
    axes[-1].set_ylabel("tracking error g_t - z_t")
    axes[-1].legend(**{**legend_below, "ncol": 1})
    return fig


def plot_skill_switch(plant: LatentPlant, controller: LatentController, goal_table, skill_labels,
                      disturbance=0.0):
    """Two (or more) skills in sequence on a multi-channel latent: latents with and without the
    integrator reset (top), and the scaled integral term ``s_t = W i_t`` that multiplies ``K_I``
    (bottom), one column per channel."""
    goal_table = np.asarray(goal_table, dtype=float)
    responses = {reset: simulate_switching_loop(plant, controller, goal_table, skill_labels, reset=reset,
                                                disturbance=disturbance) for reset in (True, False)}
    proportional = simulate_switching_loop(plant, LatentController(controller.kp), goal_table, skill_labels,
                                           disturbance=disturbance)
    channels = goal_table.shape[1]
    fig = _new_figure(5.0 * channels, 5.5)
    axes = np.asarray(fig.subplots(2, channels, sharex=True)).reshape(2, channels)
    switches = np.flatnonzero(np.diff(np.asarray(skill_labels))) + 1
    for channel in range(channels):
        top, bottom = axes[0, channel], axes[1, channel]
        top.plot(proportional.time, proportional.latent[:, channel], color="grey", lw=1, label="P only")
        for reset, style in ((True, "-"), (False, "--")):
            name = "reset at switch" if reset else "no reset"
            top.plot(responses[reset].time, responses[reset].latent[:, channel], style, label=name)
            bottom.plot(responses[reset].time, responses[reset].integral[:, channel], style, label=name)
        top.step(proportional.time, proportional.goal[:, channel], "k:", where="post", label="goal g_t")
        for axis in (top, bottom):
            for number, switch in enumerate(switches):
                axis.axvline(switch, color="grey", lw=0.8, label=None if number else "skill switch")
        top.set_title(f"latent channel {channel}, {controller.label}", fontsize=9)
        bottom.set_xlabel("step t")
    axes[0, 0].set_ylabel("latent z")
    axes[1, 0].set_ylabel("integral term s_t = W i_t" if controller.integrator == "window" else "integral term s_t")
    axes[0, -1].legend(fontsize=7)
    return fig
