"""Control-theory side of the paper: linear head <=> P controller, integrators, python-control loops.

Conventions shared with :mod:`latentpi_lite.core.model` and :mod:`latentpi_lite.core.integrator` (so the
notebook's algebra is the model's):

* A linear action head ``u = M z + b`` with the weight ``M`` of shape ``(action_dim, latent_dim)``
  (the paper writes this matrix ``W`` too; here ``W`` is only the integrator's window length).
* The paper's integrator feature ``i_t = (1/W) sum_{w=0}^{W-1} (g - z_{t-w})``.
  At the start of a sequence (or right after a skill switch, which resets the window) fewer than
  ``W`` past latents exist; the missing terms are **dropped, and the sum is still divided by W**.
  This is a causal FIR filter ``(1/W) sum_w q^{-w}`` on the error ``e_t = g - z_t`` started from
  zero state, so a reset is exactly "set the filter state to zero", and the python-control
  transfer function of the integrator describes it with no special case at the boundary.
* The paper's Eq. 6 scales the feature by the window: ``u = K_P e_t + W K_I i_t``, so the integral
  term is ``K_I s_t`` with ``s_t = W i_t = sum_{w<W} e_{t-w}`` (a windowed *sum*). Sec. III-A writes
  ``K_I i_t`` instead: the same controllers, with Sec. III-A's ``K_I`` equal to Eq. 6's times ``W``.
  ``K_I`` here is always Eq. 6's (the weight of each error in the window). The leaky alternative
  is the exponential average ``i_t = leak i_{t-1} + (1 - leak) e_t`` scaled by ``1/(1 - leak)``,
  i.e. the leaky sum ``K_I sum_k leak^k e_{t-k}``; the true (unbounded) integral is
  ``K_I sum_{k<=t} e_k``.
* With per-step skill labels the goal is ``g_t = G[delta_t]`` and, as in the paper (Sec. III-C),
  the integrator compares the *current* goal with past latents: ``(1/W) sum_w (g_t - z_{t-w})``.
  ``reset=True`` (the project's convention, notebook 01's section "The reset convention") restarts
  the window at every switch; ``reset=False`` is the no-reset ablation.
* The latent plants are idealised linear models of what an encoder's latent does under the
  actions (notebook 01, Sec. 3), not models of a learned latent.
* Loop analysis is SISO: a latent of dimension ``d`` with diagonal gains is ``d`` independent
  channels, each the scalar loop studied here. Time is in steps (``dt = 1``); gains are per step.

Where things are (all importable from here):

============================================ =================================================
:mod:`~latentpi_lite.core.control_algebra`   ``p_from_linear``, ``linear_from_p``; the integrator
                                             features ``window_integral``, ``leaky_integral``,
                                             ``switching_window_integral``,
                                             ``switching_leaky_integral``
:mod:`~latentpi_lite.core.control_loops`     integrator transfer functions, ``LatentController``,
                                             ``LatentPlant``, closed loops, steady state,
                                             simulation, ``scaled_integral_feature``, sweeps
:mod:`~latentpi_lite.core.control_stability` ``jury_stable``, ``ki_stability_limit``,
                                             ``step_metrics`` (overshoot, settling time)
:mod:`~latentpi_lite.core.control_plots`     notebook 01's figures (``plot_*``)
============================================ =================================================
"""

from latentpi_lite.core.control_algebra import (leaky_integral, linear_from_p, p_from_linear,
                                                switching_leaky_integral, switching_window_integral,
                                                window_integral)
from latentpi_lite.core.control_loops import (ClosedLoop, LatentController, LatentPlant, LoopResponse,
                                              SwitchingResponse, characteristic_polynomial, closed_loop,
                                              closed_loop_poles, latent_plant, leaky_integrator_tf,
                                              offset_reduction_factor, offset_sweep, ramp_tracking_error,
                                              scaled_integral_feature, simulate_loop,
                                              simulate_switching_loop, spectral_radius,
                                              spectral_radius_sweep, steady_state_offset,
                                              true_integrator_tf, window_integrator_tf)
from latentpi_lite.core.control_stability import StepMetrics, jury_stable, ki_stability_limit, step_metrics
from latentpi_lite.core.control_plots import (plot_integrator_bode, plot_linear_vs_p, plot_skill_switch,
                                              plot_stability, plot_steady_state, plot_step_responses)

__all__ = [
    "p_from_linear", "linear_from_p", "window_integral", "leaky_integral", "switching_window_integral",
    "switching_leaky_integral", "window_integrator_tf", "leaky_integrator_tf", "true_integrator_tf",
    "LatentController", "LatentPlant", "latent_plant", "ClosedLoop", "closed_loop",
    "characteristic_polynomial", "closed_loop_poles", "spectral_radius", "steady_state_offset",
    "offset_reduction_factor", "ramp_tracking_error", "LoopResponse", "simulate_loop",
    "SwitchingResponse", "scaled_integral_feature", "simulate_switching_loop", "spectral_radius_sweep",
    "offset_sweep", "jury_stable", "ki_stability_limit", "StepMetrics", "step_metrics",
    "plot_linear_vs_p", "plot_integrator_bode", "plot_step_responses", "plot_stability",
    "plot_steady_state", "plot_skill_switch",
]
