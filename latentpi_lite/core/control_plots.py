"""Notebook 01's figures of the latent loops. Each function returns a matplotlib ``Figure``
(not shown); :func:`latentpi_lite.experiments.notebook01.notebook01_figures` saves them."""

from __future__ import annotations

import math

import numpy as np

from latentpi_lite.core.control_algebra import p_from_linear
from latentpi_lite.core.control_loops import (LatentController, LatentPlant, characteristic_polynomial,
                                              offset_sweep, ramp_tracking_error, simulate_loop,
                                              simulate_switching_loop, spectral_radius_sweep,
                                              steady_state_offset)


def _new_figure(width: float, height: float):
    from matplotlib.figure import Figure  # not pyplot: no global state, nothing shown twice

    return Figure(figsize=(width, height), layout="constrained")



def plot_linear_vs_p(weight, bias_in_range, bias_off_range, latent_span=(-2.0, 2.0)):
    """Actions of ``u = W z + b`` and of its P form ``K (g - z)`` along a 1-D latent, for a bias
    inside and one outside range(W). ``weight``: ``(action_dim, 1)``."""
    weight = np.asarray(weight, dtype=float)
    if weight.ndim != 2 or weight.shape[1] != 1:
        raise ValueError(f"plot_linear_vs_p draws a 1-D latent: weight must be (action_dim, 1), got {weight.shape}")
    latents = np.linspace(*latent_span, 50)[:, None]                            # (N, 1)
    fig = _new_figure(9.0, 3.4)
    axes = fig.subplots(1, 2, sharey=True)
    for axis, bias, title in ((axes[0], bias_in_range, "b in range(W): exact"),
                              (axes[1], bias_off_range, "b not in range(W)")):
        bias = np.asarray(bias, dtype=float)
        gain, goal, residual = p_from_linear(weight, bias, return_residual=True)
        linear_action = latents @ weight.T + bias                               # (N, action_dim)
        p_action = (goal - latents) @ gain.T
        for channel in range(weight.shape[0]):
            line, = axis.plot(latents[:, 0], linear_action[:, channel], label=f"W z + b, u[{channel}]")
            axis.plot(latents[:, 0], p_action[:, channel], "--", color=line.get_color(),
                      label=f"K (g - z), u[{channel}]")
        axis.axvline(goal[0], color="grey", lw=0.8)
        axis.set_title(f"{title}\n|residual| = {np.linalg.norm(residual):.3g}")
        axis.set_xlabel("latent z")
    axes[0].set_ylabel("action u")
    axes[1].legend(fontsize=7)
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


def plot_step_responses(plants, controllers, steps: int = 120, disturbance_at: int = 60,
                        disturbance: float = 0.5):
    """Latent ``z_t`` for a unit goal step at ``t = 0`` and an input-disturbance step at
    ``disturbance_at``, one panel per plant, one line per controller."""
    fig = _new_figure(10.0, 3.6)
    axes = np.atleast_1d(fig.subplots(1, len(plants)))
    disturbance_signal = np.where(np.arange(steps) >= disturbance_at, disturbance, 0.0)
    for axis, plant in zip(axes, plants):
        for controller in controllers:
            response = simulate_loop(plant, controller, steps, goal=1.0, disturbance=disturbance_signal)
            axis.plot(response.time, response.latent, label=controller.label)
        axis.axhline(1.0, color="black", lw=0.8, ls=":")
        axis.axvline(disturbance_at, color="grey", lw=0.8)
        axis.set_title(plant.label)
        axis.set_xlabel("step t")
    axes[0].set_ylabel("latent z (goal 1)")
    axes[-1].legend(fontsize=7)
    return fig


def plot_stability(plants, kp: float, ki_values, windows=(1, 2, 5, 10, 20), pole_window: int = 5):
    """Closed-loop poles of the integrator plant's window-PI loop as ``K_I`` grows (left) and the
    spectral radius against ``K_I`` for several ``W`` and the true integral, per plant."""
    ki_values = np.asarray(ki_values, dtype=float)
    fig = _new_figure(12.0, 3.8)
    axes = fig.subplots(1, 1 + len(plants))
    angle = np.linspace(0, 2 * np.pi, 200)
    axes[0].plot(np.cos(angle), np.sin(angle), color="black", lw=0.8)
    poles = [np.roots(characteristic_polynomial(plants[0], LatentController(kp, float(ki), "window",
                                                                           window=pole_window)))
             for ki in ki_values]                    # K_I = 0 has fewer poles (no integrator)
    pole_ki = np.concatenate([np.full(p.size, ki) for p, ki in zip(poles, ki_values)])
    poles = np.concatenate(poles)
    colours = axes[0].scatter(poles.real, poles.imag, s=6, cmap="viridis", c=pole_ki)
    fig.colorbar(colours, ax=axes[0], label="K_I")
    axes[0].set_aspect("equal")
    axes[0].set_title(f"poles, {plants[0].kind} plant, W={pole_window}, K_P={kp:g}")
    for axis, plant in zip(axes[1:], plants):
        sweep_windows = list(windows) + [None]
        radius = spectral_radius_sweep(plant, kp, ki_values, sweep_windows)
        for row, window in enumerate(sweep_windows):
            axis.plot(ki_values, radius[row], label="true integral" if window is None else f"W={window}")
        axis.axhline(1.0, color="black", lw=0.8, ls=":")
        axis.set_ylim(0, 1.6)
        axis.set_title(f"{plant.label}, K_P={kp:g}")
        axis.set_xlabel("K_I")
        axis.set_ylabel("spectral radius (stable < 1)")
    axes[-1].legend(fontsize=7)
    return fig


def plot_steady_state(plants, kp: float, ki: float, windows=(1, 2, 5, 10, 20), steps: int = 800,
                      ramp_rate: float = 0.01, ramp_window: int = 10):
    """Left panels: constant-disturbance offset against ``W`` (closed form line, simulation dots,
    P and true-PI levels), one per plant. Right: tracking error for a goal ramp on the first
    plant with P, window PI and true PI, with the closed-form limits dotted."""
    fig = _new_figure(12.0, 3.8)
    axes = fig.subplots(1, len(plants) + 1)
    for axis, plant in zip(axes, plants):
        table = offset_sweep(plant, kp, ki, windows, steps)
        axis.plot(table["windows"], table["closed_form"], "-", label="window PI, closed form")
        axis.plot(table["windows"], table["simulated"], "o", label="window PI, simulated")
        axis.axhline(steady_state_offset(plant, LatentController(kp)), color="C3", ls="--", label="P")
        axis.axhline(0.0, color="C2", ls="--", label="true PI")
        axis.set_title(f"{plant.label}\noffset under unit input disturbance")
        axis.set_xlabel("window W")
        axis.set_ylabel("steady-state latent offset")
    axes[0].legend(fontsize=7)
    plant = plants[0]
    time = np.arange(steps)
    for controller in (LatentController(kp), LatentController(kp, ki, "window", window=ramp_window),
                       LatentController(kp, ki, "true")):
        response = simulate_loop(plant, controller, steps, goal=ramp_rate * time)
        line, = axes[-1].plot(time, response.goal - response.latent, label=controller.label)
        limit = ramp_tracking_error(plant, controller, ramp_rate)
        if math.isfinite(limit):
            axes[-1].axhline(limit, color=line.get_color(), ls=":")
    axes[-1].set_title(f"{plant.label}\ngoal ramp {ramp_rate:g}/step: error g - z")
    axes[-1].set_xlabel("step t")
    axes[-1].legend(fontsize=7)
    return fig


def plot_skill_switch(plant: LatentPlant, controller: LatentController, goal_table, skill_labels,
                      disturbance=0.0):
    """Two (or more) skills in sequence on a multi-channel latent: latents with and without the
    integrator reset (top), and the integral term ``s_t`` (bottom), one column per channel."""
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
            for switch in switches:
                axis.axvline(switch, color="grey", lw=0.8)
        top.set_title(f"latent channel {channel}, {controller.label}", fontsize=9)
        bottom.set_xlabel("step t")
    axes[0, 0].set_ylabel("latent z")
    axes[1, 0].set_ylabel("integral term s_t")
    axes[0, -1].legend(fontsize=7)
    return fig
