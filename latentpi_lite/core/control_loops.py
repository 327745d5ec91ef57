"""Latent loops with python-control: integrators as transfer functions, controllers, plants,
closed loops, steady state, simulation, and the sweeps notebook 01 plots.

SISO, ``dt = 1`` step, gains per step (conventions: :mod:`latentpi_lite.core.control_algebra`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from latentpi_lite import validate
from latentpi_lite.core.control_algebra import (check_leak, check_switching,
                                                switching_leaky_integral, switching_window_integral)

# python-control is imported inside the functions that need it: it alone takes seconds to import.


# ---------------------------------------------------------------------------------------------
# Integrators as discrete-time transfer functions (python-control, dt = 1 step)
# ---------------------------------------------------------------------------------------------

def window_integrator_tf(window: int, dt: float = 1):
    """The window average ``(1/W) sum_{w<W} q^{-w} = (q^{W-1} + ... + 1) / (W q^{W-1})``.

    An FIR filter: all poles at 0, DC gain 1, zeros at ``exp(2 pi j k / W)``, ``k = 1..W-1``
    (a frequency that fits a whole number of periods into the window averages to 0).
    """
    import control as ct

    window = validate.check_count(window, "window", 1)
    denominator = np.zeros(window)
    denominator[0] = 1.0
    return ct.tf(np.full(window, 1.0 / window), denominator, dt)


def leaky_integrator_tf(leak: float, dt: float = 1):
    """The leaky average ``(1 - lambda) q / (q - lambda)``: one pole at ``lambda``, DC gain 1."""
    import control as ct

    leak = check_leak(leak)
    return ct.tf([1.0 - leak, 0.0], [1.0, -leak], dt)


def true_integrator_tf(dt: float = 1):
    """The running sum ``sum_{k<=t} e_k``: ``q / (q - 1)``, a pole on the unit circle (DC gain inf)."""
    import control as ct

    return ct.tf([1.0, 0.0], [1.0, -1.0], dt)


_INTEGRATORS = ("none", "window", "leaky", "true")
_PLANTS = ("integrator", "lag")


@dataclass(frozen=True)
class LatentController:
    """One channel of a latent skill controller ``u_t = K_P e_t + K_I s_t``, ``e_t = g - z_t``.

    ``s_t`` is the integral term already scaled as the paper's Eq. 6 scales it:

    ============ ================================================= ==========================
    integrator   ``s_t``                                           needs
    ============ ================================================= ==========================
    ``"none"``   0 (the latent P controller)
    ``"window"`` ``W i_t = sum_{w<W} e_{t-w}`` (paper)             ``window``
    ``"leaky"``  ``i_t/(1-lambda) = sum_k lambda^k e_{t-k}``       ``leak``
    ``"true"``   ``sum_{k<=t} e_k`` (unbounded integral)
    ============ ================================================= ==========================
    """

    kp: float                      # K_P, proportional gain (per step)
    ki: float = 0.0                # K_I, integral gain (per step), multiplies s_t
    integrator: str = "none"       # which integral term, see the table above
    window: int | None = None      # W, the paper's window length ("window" only)
    leak: float | None = None      # lambda in [0, 1) ("leaky" only)

    def __post_init__(self):
        if self.integrator not in _INTEGRATORS:
            raise ValueError(f"integrator must be one of {_INTEGRATORS}, got {self.integrator!r}")
        for name in ("kp", "ki"):
            value = getattr(self, name)
            if not validate.is_number(value) \
                    or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self.integrator == "window":
            validate.check_count(self.window, "window", 1)
        elif self.window is not None:
            raise ValueError(f"window={self.window!r} is only used by integrator='window', "
                             f"not {self.integrator!r}")
        if self.integrator == "leaky":
            check_leak(self.leak)
        elif self.leak is not None:
            raise ValueError(f"leak={self.leak!r} is only used by integrator='leaky', not {self.integrator!r}")
        if self.integrator == "none" and self.ki != 0:
            raise ValueError(f"ki={self.ki!r} with integrator='none': choose an integrator or ki=0")

    @property
    def label(self) -> str:
        if self.integrator == "none":
            return f"P (K_P={self.kp:g})"
        if self.integrator == "window":
            detail = f"window W={self.window}"
        elif self.integrator == "leaky":
            detail = f"leaky lambda={self.leak:g}"
        else:
            detail = "true integral"
        return f"PI {detail} (K_P={self.kp:g}, K_I={self.ki:g})"

    def integral_tf(self, dt: float = 1):
        """Transfer function from ``e`` to the scaled integral term ``s``."""
        if self.integrator == "window":
            return self.window * window_integrator_tf(self.window, dt)
        if self.integrator == "leaky":
            return leaky_integrator_tf(self.leak, dt) * (1.0 / (1.0 - self.leak))
        if self.integrator == "true":
            return true_integrator_tf(dt)
        raise ValueError("a P controller has no integral term")

    def transfer_function(self, dt: float = 1):
        """``C(q) = K_P + K_I S(q)`` from ``e`` to ``u``."""
        import control as ct

        if self.integrator == "none" or self.ki == 0:    # no hidden pole of a disconnected integrator
            return ct.tf([float(self.kp)], [1.0], dt)
        return float(self.kp) + float(self.ki) * self.integral_tf(dt)

    def polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """``(numerator, denominator)`` of ``C(q)`` in descending powers of ``q`` (numpy), e.g.
        the paper's window: ``(K_P q^{W-1} + K_I (q^{W-1} + ... + 1)) / q^{W-1}``."""
        kp, ki = float(self.kp), float(self.ki)
        if self.integrator == "none" or ki == 0.0:   # K_I = 0: the integrator's mode is disconnected
            return np.array([kp]), np.array([1.0])
        if self.integrator == "window":
            numerator = np.full(self.window, ki)
            numerator[0] += kp
            denominator = np.zeros(self.window)
            denominator[0] = 1.0
            return numerator, denominator
        pole = self.leak if self.integrator == "leaky" else 1.0    # K_P + K_I q / (q - pole)
        return np.array([kp + ki, -kp * pole]), np.array([1.0, -pole])

    def dc_gain(self) -> float:
        """``C(1)``: ``K_P``, ``K_P + W K_I``, ``K_P + K_I/(1-lambda)``, or ``inf`` (true PI, K_I != 0)."""
        if self.integrator == "none":
            return float(self.kp)
        if self.integrator == "window":
            return float(self.kp + self.window * self.ki)
        if self.integrator == "leaky":
            return float(self.kp + self.ki / (1.0 - self.leak))
        return float(self.kp) if self.ki == 0 else math.copysign(math.inf, self.ki)


@dataclass(frozen=True)
class LatentPlant:
    """One channel of a latent plant ``z_{t+1} = a z_t + b (u_t + d_t)`` (``d``: input disturbance).

    ``"integrator"``: ``a = 1, b = gain``, i.e. ``P(q) = gain / (q - 1)`` (the latent moves by the
    action; DC gain inf). ``"lag"``: a first-order lag ``a = pole, b = (1 - pole) gain``, i.e.
    ``P(q) = (1 - pole) gain / (q - pole)`` with DC gain ``gain``.
    """

    kind: str = "integrator"      # "integrator" or "lag"
    gain: float = 1.0             # b for the integrator, the DC gain for the lag
    pole: float = 0.8             # the lag's pole a in [0, 1) (ignored by "integrator")

    def __post_init__(self):
        if self.kind not in _PLANTS:
            raise ValueError(f"plant kind must be one of {_PLANTS}, got {self.kind!r}")
        if not (isinstance(self.gain, (int, float, np.integer, np.floating)) and math.isfinite(self.gain)
                and self.gain != 0):
            raise ValueError(f"plant gain must be a finite non-zero number, got {self.gain!r}")
        if self.kind == "lag" and not 0.0 <= float(self.pole) < 1.0:
            raise ValueError(f"lag pole must be in [0, 1), got {self.pole!r}")

    @property
    def label(self) -> str:
        if self.kind == "integrator":
            return f"integrator z+ = z + {self.gain:g} u"
        return f"lag z+ = {self.pole:g} z + {(1 - self.pole) * self.gain:g} u"

    def difference_equation(self) -> tuple[float, float]:
        """``(a, b)`` of ``z_{t+1} = a z_t + b (u_t + d_t)``."""
        if self.kind == "integrator":
            return 1.0, float(self.gain)
        return float(self.pole), float((1.0 - self.pole) * self.gain)

    def transfer_function(self, dt: float = 1):
        """``P(q) = b / (q - a)`` from ``u + d`` to ``z``."""
        import control as ct

        a, b = self.difference_equation()
        return ct.tf([b], [1.0, -a], dt)

    def dc_gain(self) -> float:
        return math.inf if self.kind == "integrator" else float(self.gain)


def latent_plant(kind: str = "integrator", gain: float = 1.0, pole: float = 0.8) -> LatentPlant:
    """Shorthand for :class:`LatentPlant` (``latent_plant("lag", pole=0.9).transfer_function()``)."""
    return LatentPlant(kind=kind, gain=gain, pole=pole)


# ---------------------------------------------------------------------------------------------
# Closed loops: poles, closed-form steady state, simulation
# ---------------------------------------------------------------------------------------------

class ClosedLoop(NamedTuple):
    """The loop ``u = C (g - z)``, ``z = P (u + d)`` as python-control transfer functions."""

    goal_to_latent: object          # T = CP / (1 + CP)
    disturbance_to_latent: object   # P / (1 + CP)
    goal_to_action: object          # C / (1 + CP)
    disturbance_to_action: object   # -CP / (1 + CP)


def closed_loop(plant: LatentPlant, controller: LatentController, dt: float = 1) -> ClosedLoop:
    """Close the loop with ``control.feedback`` (no pole-zero cancellation, so every transfer
    function's denominator is the characteristic polynomial ``den_C den_P + num_C num_P``)."""
    import control as ct

    if not isinstance(plant, LatentPlant) or not isinstance(controller, LatentController):
        raise ValueError(f"closed_loop(plant: LatentPlant, controller: LatentController), got "
                         f"{type(plant).__name__}, {type(controller).__name__}")
    plant_tf = plant.transfer_function(dt)
    controller_tf = controller.transfer_function(dt)
    loop = controller_tf * plant_tf
    return ClosedLoop(
        goal_to_latent=ct.feedback(loop, 1),
        disturbance_to_latent=ct.feedback(plant_tf, controller_tf),
        goal_to_action=ct.feedback(controller_tf, plant_tf),
        disturbance_to_action=-ct.feedback(loop, 1),
    )


def characteristic_polynomial(plant: LatentPlant, controller: LatentController) -> np.ndarray:
    """``den_C(q) den_P(q) + num_C(q) num_P(q)`` (descending powers), from numpy polynomials
    alone: fast enough for sweeps; its roots are the closed-loop poles."""
    controller_num, controller_den = controller.polynomials()
    a, b = plant.difference_equation()
    return np.polyadd(np.polymul(controller_den, [1.0, -a]), np.polymul(controller_num, [b]))


def closed_loop_poles(plant: LatentPlant, controller: LatentController) -> np.ndarray:
    """Roots of the characteristic polynomial (``control.poles`` of goal -> latent)."""
    import control as ct

    return np.asarray(ct.poles(closed_loop(plant, controller).goal_to_latent))


def spectral_radius(plant: LatentPlant, controller: LatentController) -> float:
    """``max |pole|``: the loop is stable iff < 1; the error decays like ``radius**t``."""
    return float(np.max(np.abs(closed_loop_poles(plant, controller))))


def require_stable(plant: LatentPlant, controller: LatentController) -> None:
    """ValueError naming the loop unless ``plant`` with ``controller`` is stable (spectral radius < 1)."""
    radius = spectral_radius(plant, controller)
    if not radius < 1.0:
        raise ValueError(f"the loop {plant.label} with {controller.label} is unstable "
                         f"(spectral radius {radius:.4f} >= 1): it has no steady state")


def steady_state_offset(plant: LatentPlant, controller: LatentController,
                        disturbance: float = 1.0) -> float:
    """Final latent ``z_inf`` (goal 0) under a constant input disturbance ``d``, in closed form.

    Final-value theorem on ``z = P/(1 + CP) d``: ``z_inf = P(1) d / (1 + C(1) P(1))``, which is
    ``d / C(1)`` for the integrator plant (``P(1) = inf``) and 0 when ``C(1) = inf`` (true PI).
    Raises ValueError if the loop is unstable.
    """
    require_stable(plant, controller)
    plant_dc, controller_dc = plant.dc_gain(), controller.dc_gain()
    if math.isinf(controller_dc):
        return 0.0
    if math.isinf(plant_dc):
        return float(disturbance) / controller_dc
    return plant_dc * float(disturbance) / (1.0 + controller_dc * plant_dc)


def offset_reduction_factor(plant: LatentPlant, controller: LatentController) -> float:
    """How much the integral term shrinks the constant-disturbance offset of the P controller
    with the same ``K_P``: ``z_inf(PI) / z_inf(P)``, in closed form.

    Integrator plant: ``K_P / C(1)`` (``K_P / (K_P + W K_I)`` for the paper's window); lag plant:
    ``(1 + K_P P(1)) / (1 + C(1) P(1))``. Finite for every window and leak (finite ``C(1)``), zero
    only for the true integrator. Raises ValueError if either loop is unstable.
    """
    p_only = LatentController(kp=controller.kp)
    return steady_state_offset(plant, controller) / steady_state_offset(plant, p_only)


def ramp_tracking_error(plant: LatentPlant, controller: LatentController, ramp_rate: float) -> float:
    """Steady-state error ``g_t - z_t`` while the goal moves as ``g_t = ramp_rate * t``.

    ``e_inf = ramp_rate / K_v`` with the velocity constant ``K_v = lim_{q->1} (q - 1) C(q) P(q)``:
    integrator plant ``K_v = b C(1)`` (``inf`` for true PI, so ``e_inf = 0``); lag plant ``K_v = 0``
    (``e_inf = inf``, the error grows without bound) unless true PI, where ``K_v = K_I P(1)``.
    Raises ValueError if the loop is unstable.
    """
    require_stable(plant, controller)
    _, plant_b = plant.difference_equation()
    controller_dc = controller.dc_gain()
    ramp_rate = float(ramp_rate)
    if plant.kind == "integrator":
        velocity_constant = math.inf if math.isinf(controller_dc) else plant_b * controller_dc
    else:
        velocity_constant = controller.ki * plant.dc_gain() if math.isinf(controller_dc) else 0.0
    if velocity_constant == 0.0:
        return math.copysign(math.inf, ramp_rate) if ramp_rate else 0.0
    return ramp_rate / velocity_constant


class LoopResponse(NamedTuple):
    """A simulated SISO loop; every field has shape ``(steps,)``."""

    time: np.ndarray          # t = 0 .. steps-1
    goal: np.ndarray          # g_t
    disturbance: np.ndarray   # d_t (added to the action at the plant input)
    latent: np.ndarray        # z_t
    action: np.ndarray        # u_t (the controller's output, before d is added)


def _signal(value, steps: int, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return np.full(steps, float(array))
    if array.shape != (steps,):
        raise ValueError(f"{name} must be a scalar or have shape ({steps},), got {array.shape}")
    return array


def simulate_loop(plant: LatentPlant, controller: LatentController, steps: int,
                  goal=1.0, disturbance=0.0) -> LoopResponse:
    """Simulate the loop from zero state with ``control.forced_response`` (by superposition of
    the goal and disturbance channels). ``goal`` and ``disturbance``: scalars (constant from
    ``t = 0``) or arrays of shape ``(steps,)``."""
    import control as ct

    validate.check_count(steps, "steps", 2)
    goal_signal = _signal(goal, steps, "goal")
    disturbance_signal = _signal(disturbance, steps, "disturbance")
    loop = closed_loop(plant, controller)
    time = np.arange(steps, dtype=float)

    def respond(system, signal):
        return np.asarray(ct.forced_response(system, time, signal).outputs).reshape(steps)

    latent = respond(loop.goal_to_latent, goal_signal) + respond(loop.disturbance_to_latent, disturbance_signal)
    action = respond(loop.goal_to_action, goal_signal) + respond(loop.disturbance_to_action, disturbance_signal)
    return LoopResponse(np.arange(steps), goal_signal, disturbance_signal, latent, action)


class SwitchingResponse(NamedTuple):
    """A simulated multi-channel loop with switching skills."""

    time: np.ndarray            # (T,)
    skill_labels: np.ndarray    # (T,) the active skill delta_t
    goal: np.ndarray            # (T, d) g_t = G[delta_t]
    latent: np.ndarray          # (T, d) z_t
    action: np.ndarray          # (T, d) u_t
    integral: np.ndarray        # (T, d) the scaled integral term s_t that entered u_t


def scaled_integral_feature(controller: LatentController, latent_history: np.ndarray,
                            skill_labels: np.ndarray, goal_table: np.ndarray,
                            reset: bool = True) -> np.ndarray:
    """The term ``s_t`` that multiplies ``K_I`` (see :class:`LatentController`), for every step.

    Shapes as :func:`switching_window_integral`. ``"window"``: ``W i_t``; ``"leaky"``:
    ``i_t / (1 - lambda)``; ``"true"``: the window sum with ``W = T`` (longer than the sequence);
    ``"none"``: zeros.
    """
    latent_history = np.asarray(latent_history, dtype=float)
    if controller.integrator == "window":
        return controller.window * switching_window_integral(
            latent_history, skill_labels, goal_table, controller.window, reset)
    if controller.integrator == "leaky":
        return switching_leaky_integral(
            latent_history, skill_labels, goal_table, controller.leak, reset) / (1.0 - controller.leak)
    if controller.integrator == "true":
        horizon = latent_history.shape[-2]
        return horizon * switching_window_integral(latent_history, skill_labels, goal_table, horizon, reset)
    check_switching(latent_history, skill_labels, goal_table)
    return np.zeros_like(latent_history)


def simulate_switching_loop(plant: LatentPlant, controller: LatentController, goal_table: np.ndarray,
                            skill_labels: np.ndarray, reset: bool = True, disturbance=0.0,
                            initial_latent=None) -> SwitchingResponse:
    """Run skills in sequence on a ``d``-channel latent plant with diagonal gains.

    ``u_t = K_P (g_t - z_t) + K_I s_t`` with ``s_t`` from :func:`scaled_integral_feature` on the
    latents seen so far (the same formula the model uses), ``z_{t+1} = a z_t + b (u_t + d_t)``.

    ============== ==================== ===============================================
    argument       shape                meaning
    ============== ==================== ===============================================
    goal_table     ``(n_skills, d)``    goals ``G``
    skill_labels   ``(T,)`` int         the skill schedule ``delta_t``
    reset          bool                 reset the integrator at every switch
    disturbance    scalar, ``(d,)`` or ``(T, d)``  input disturbance ``d_t``
    initial_latent ``(d,)`` or None     ``z_0`` (default 0)
    ============== ==================== ===============================================

    The loop is sequential by nature (``z_{t+1}`` needs ``u_t``, which needs ``z_t``), so this
    steps through time; the integral at step ``t`` is evaluated on the prefix ``z_{0..t}``.
    """
    goal_table = np.asarray(goal_table, dtype=float)
    skill_labels = np.asarray(skill_labels)
    if skill_labels.ndim != 1 or skill_labels.size < 1:
        raise ValueError(f"skill_labels must have shape (T,) with T >= 1, got {skill_labels.shape}")
    if goal_table.ndim != 2:
        raise ValueError(f"goal_table must have shape (n_skills, d), got {goal_table.shape}")
    steps, latent_dim = skill_labels.shape[0], goal_table.shape[1]
    check_switching(np.zeros((steps, latent_dim)), skill_labels, goal_table)
    disturbance = np.asarray(disturbance, dtype=float)
    if disturbance.shape not in ((), (latent_dim,), (steps, latent_dim)):
        raise ValueError(f"disturbance must be a scalar, ({latent_dim},) or ({steps}, {latent_dim}), "
                         f"got shape {disturbance.shape}")
    disturbance = np.broadcast_to(disturbance, (steps, latent_dim))
    latent = np.zeros((steps, latent_dim))
    if initial_latent is not None:
        initial_latent = np.asarray(initial_latent, dtype=float)
        if initial_latent.shape != (latent_dim,):
            raise ValueError(f"initial_latent must have shape ({latent_dim},), got {initial_latent.shape}")
        latent[0] = initial_latent
    a, b = plant.difference_equation()
    goal = goal_table[skill_labels]
    action = np.zeros((steps, latent_dim))
    integral = np.zeros((steps, latent_dim))
    for t in range(steps):
        integral[t] = scaled_integral_feature(controller, latent[: t + 1], skill_labels[: t + 1],
                                              goal_table, reset)[-1]
        action[t] = controller.kp * (goal[t] - latent[t]) + controller.ki * integral[t]
        if t + 1 < steps:
            latent[t + 1] = a * latent[t] + b * (action[t] + disturbance[t])
    return SwitchingResponse(np.arange(steps), skill_labels, goal, latent, action, integral)


# ---------------------------------------------------------------------------------------------
# Sweeps for notebook 01's figures
# ---------------------------------------------------------------------------------------------

def spectral_radius_sweep(plant: LatentPlant, kp: float, ki_values, windows) -> np.ndarray:
    """``max |pole|`` of the window-PI loop for every ``(W, K_I)``: shape ``(len(windows), len(ki_values))``.

    A window of ``None`` stands for the true (unbounded) integral. Uses the roots of
    :func:`characteristic_polynomial` (the same poles as :func:`closed_loop_poles`, without
    building python-control objects per grid point).
    """
    ki_values = np.asarray(ki_values, dtype=float)
    if ki_values.ndim != 1 or ki_values.size < 1:
        raise ValueError(f"ki_values must be a non-empty 1-D sequence, got shape {ki_values.shape}")
    radius = np.empty((len(windows), ki_values.size))
    for row, window in enumerate(windows):
        for column, ki in enumerate(ki_values):
            controller = (LatentController(kp, float(ki), "true") if window is None
                          else LatentController(kp, float(ki), "window", window=window))
            radius[row, column] = np.max(np.abs(np.roots(characteristic_polynomial(plant, controller))))
    return radius


def offset_sweep(plant: LatentPlant, kp: float, ki: float, windows, steps: int = 800,
                 disturbance: float = 1.0) -> dict[str, np.ndarray]:
    """Constant-disturbance offset of the window-PI loop for each ``W``: closed form vs simulation.

    Returns ``{"windows": (n,), "closed_form": (n,), "simulated": (n,), "reduction_factor": (n,)}``;
    ``simulated`` is ``z`` at the last of ``steps`` steps of :func:`simulate_loop` (goal 0).
    """
    closed_form, simulated, factor = [], [], []
    for window in windows:
        controller = LatentController(kp, ki, "window", window=window)
        closed_form.append(steady_state_offset(plant, controller, disturbance))
        factor.append(offset_reduction_factor(plant, controller))
        simulated.append(simulate_loop(plant, controller, steps, goal=0.0, disturbance=disturbance).latent[-1])
    return {"windows": np.asarray(windows), "closed_form": np.asarray(closed_form),
            "simulated": np.asarray(simulated), "reduction_factor": np.asarray(factor)}

