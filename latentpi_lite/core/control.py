"""Control-theory side of the paper: linear head <=> P controller, integrators, python-control loops.

Conventions shared with :mod:`latentpi_lite.core.model` (so the notebook's algebra is the model's):

* A linear action head ``u = W z + b`` with ``W`` of shape ``(action_dim, latent_dim)``.
* The paper's integrator feature ``i_t = (1/W) sum_{w=0}^{W-1} (g - z_{t-w})``.
  At the start of a sequence (or right after a skill switch, which resets the window) fewer than
  ``W`` past latents exist; the missing terms are **dropped, and the sum is still divided by W**.
  This is a causal FIR filter ``(1/W) sum_w q^{-w}`` on the error ``e_t = g - z_t`` started from
  zero state, so a reset is exactly "set the filter state to zero", and the python-control
  transfer function of the integrator describes it with no special case at the boundary.
* The paper's Eq. 6 scales the feature by the window: ``u = K_P e_t + W K_I i_t``, so the integral
  term is ``K_I sum_{w<W} e_{t-w}`` (a windowed *sum*). The leaky alternative is the exponential
  average ``i_t = leak i_{t-1} + (1 - leak) e_t`` scaled by ``1/(1 - leak)``, i.e. the leaky sum
  ``K_I sum_k leak^k e_{t-k}``; the true (unbounded) integral is ``K_I sum_{k<=t} e_k``.
* With per-step skill labels the goal is ``g_t = G[delta_t]`` and, as in the paper (Sec. III-C),
  the integrator compares the *current* goal with past latents: ``(1/W) sum_w (g_t - z_{t-w})``.
* Loop analysis is SISO: a latent of dimension ``d`` with diagonal gains is ``d`` independent
  channels, each the scalar loop studied here. Time is in steps (``dt = 1``); gains are per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

# python-control and scipy.signal are imported inside the functions that need them: the model
# imports this module for the integrators, and python-control alone takes seconds to import.


def window_integral(latent_history: np.ndarray, goal: np.ndarray, window: int) -> np.ndarray:
    """The paper's finite-window integrator for every time step of a batch of sequences.

    ============== ================ =====================================================
    argument       shape            meaning
    ============== ================ =====================================================
    latent_history ``(..., T, d)``  latent states ``z_0 .. z_{T-1}``
    goal           ``(..., d)``     the (constant) goal ``g`` the errors are taken to
    window         int >= 1         the window length ``W``
    returns        ``(..., T, d)``  ``i_t = (1/W) sum_{w=0}^{min(W,t+1)-1} (g - z_{t-w})``
    ============== ================ =====================================================

    Computed with a cumulative sum (no loop over time). Missing terms before the start of the
    sequence are dropped and the divisor stays ``W`` (see the module docstring).
    """
    window = _check_window(window)
    latent_history, goal = _check_history(latent_history, goal)
    error = goal[..., None, :] - latent_history                       # (..., T, d)
    csum = np.cumsum(error, axis=-2)
    lagged = np.zeros_like(csum)
    if window < csum.shape[-2]:
        lagged[..., window:, :] = csum[..., :-window, :]              # sum up to t - W
    return (csum - lagged) / window


# ---------------------------------------------------------------------------------------------
# Input checks shared below
# ---------------------------------------------------------------------------------------------

def _check_window(window) -> int:
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be an int >= 1, got {window!r}")
    return int(window)


def _check_leak(leak) -> float:
    if isinstance(leak, bool) or not isinstance(leak, (int, float, np.floating, np.integer)):
        raise ValueError(f"leak must be a float in [0, 1), got {leak!r}")
    if not 0.0 <= float(leak) < 1.0:
        raise ValueError(f"leak must be in [0, 1) (1 would be a true integrator), got {leak!r}")
    return float(leak)


def _check_history(latent_history, goal) -> tuple[np.ndarray, np.ndarray]:
    latent_history = np.asarray(latent_history, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if latent_history.ndim < 2:
        raise ValueError(f"latent_history must have shape (..., T, d), got {latent_history.shape}")
    if goal.shape[-1:] != latent_history.shape[-1:]:
        raise ValueError(
            f"goal last dim {goal.shape} does not match latent_history (..., T, d) = {latent_history.shape}"
        )
    return latent_history, goal


# ---------------------------------------------------------------------------------------------
# Linear head <=> P controller
# ---------------------------------------------------------------------------------------------

def p_from_linear(weight: np.ndarray, bias: np.ndarray, return_residual: bool = False,
                  rtol: float = 1e-10):
    """Rewrite a linear action head ``u = W z + b`` as a P controller ``u = K (g - z)``.

    ``K = -W`` always; the goal solves ``K g = b``, i.e. ``-W g = b``, in the least-squares sense:
    ``g = -W^+ b`` (Moore-Penrose pseudo-inverse, the minimum-norm solution when ``W`` has a null
    space, i.e. when latent_dim > rank W). The rewrite is exact iff ``b`` lies in the range of ``W``
    (always so when ``W`` has full row rank, e.g. a generic ``W`` with action_dim <= latent_dim).
    Otherwise ``u = K (g - z) + r`` with the **residual** ``r = (I - W W^+) b``: the part of ``b``
    orthogonal to range(W), a constant action offset no goal can produce.

    =============== ============================ =============================================
    argument        shape                        meaning
    =============== ============================ =============================================
    weight          ``(..., action_dim, latent_dim)`` ``W`` (a stack of heads, e.g. one per skill)
    bias            ``(..., action_dim)``          ``b``
    return_residual bool                         also return ``r``
    rtol            float                        singular values below ``rtol * max`` count as 0
    returns         ``K (..., action_dim, latent_dim)``, ``g (..., latent_dim)``
                    [, ``r (..., action_dim)``]
    =============== ============================ =============================================
    """
    weight = np.asarray(weight, dtype=float)
    bias = np.asarray(bias, dtype=float)
    if weight.ndim < 2:
        raise ValueError(f"weight must have shape (..., action_dim, latent_dim), got {weight.shape}")
    if bias.shape != weight.shape[:-1]:
        raise ValueError(
            f"bias shape {bias.shape} does not match weight (..., action_dim, latent_dim) = "
            f"{weight.shape}: expected {weight.shape[:-1]}"
        )
    gain = -weight
    goal = -np.einsum("...ij,...j->...i", np.linalg.pinv(weight, rtol=rtol), bias)
    if not return_residual:
        return gain, goal
    residual = bias - np.einsum("...ij,...j->...i", weight, -goal)   # b - W W^+ b
    return gain, goal, residual


def linear_from_p(gain: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linear head ``u = W z + b`` of a P controller ``u = K (g - z)``: ``W = -K``, ``b = K g``.

    ========= ================================= ========================
    argument  shape                             meaning
    ========= ================================= ========================
    gain      ``(..., action_dim, latent_dim)``  ``K``
    goal      ``(..., latent_dim)``              ``g``
    returns   ``W`` like ``gain``, ``b (..., action_dim)``
    ========= ================================= ========================
    """
    gain = np.asarray(gain, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if gain.ndim < 2:
        raise ValueError(f"gain must have shape (..., action_dim, latent_dim), got {gain.shape}")
    if goal.shape != gain.shape[:-2] + gain.shape[-1:]:
        raise ValueError(
            f"goal shape {goal.shape} does not match gain (..., action_dim, latent_dim) = {gain.shape}: "
            f"expected {gain.shape[:-2] + gain.shape[-1:]}"
        )
    return -gain, np.einsum("...ij,...j->...i", gain, goal)


# ---------------------------------------------------------------------------------------------
# Integrator features: leaky, and per-skill (reset on switch)
# ---------------------------------------------------------------------------------------------

def leaky_integral(latent_history: np.ndarray, goal: np.ndarray, leak: float) -> np.ndarray:
    """The leaky (exponentially weighted) alternative to the finite window.

    ============== ================ =====================================================
    argument       shape            meaning
    ============== ================ =====================================================
    latent_history ``(..., T, d)``  latent states ``z_0 .. z_{T-1}``
    goal           ``(..., d)``     the constant goal ``g``
    leak           float in [0, 1)  ``lambda``: how much of the past survives one step
    returns        ``(..., T, d)``  ``i_t = lambda i_{t-1} + (1 - lambda)(g - z_t)``, ``i_{-1} = 0``
    ============== ================ =====================================================

    Normalised like the window average (DC gain 1); ``i_t / (1 - lambda)`` is the leaky sum
    ``sum_k lambda^k e_{t-k}``, which matches a window sum of ``W = 1/(1 - lambda)`` at DC.
    Filtered with ``scipy.signal.lfilter`` along time (no Python loop).
    """
    from scipy.signal import lfilter

    leak = _check_leak(leak)
    latent_history, goal = _check_history(latent_history, goal)
    error = goal[..., None, :] - latent_history
    return lfilter([1.0 - leak], [1.0, -leak], error, axis=-2)


def _switch_terms(skill_labels: np.ndarray, window: int | None, reset: bool) -> np.ndarray:
    """``n_t``: how many past latents enter step t's integral, shape ``(..., T)``.

    The run length since the last switch (reset) or since the sequence start (no reset), capped
    at ``window`` (``None``: uncapped, for the leaky integrator).
    """
    steps = np.arange(skill_labels.shape[-1])
    if reset:
        is_segment_start = np.ones(skill_labels.shape, dtype=bool)
        is_segment_start[..., 1:] = skill_labels[..., 1:] != skill_labels[..., :-1]
        segment_start = np.maximum.accumulate(np.where(is_segment_start, steps, 0), axis=-1)
        terms = steps - segment_start + 1
    else:
        terms = np.broadcast_to(steps + 1, skill_labels.shape)
    return terms if window is None else np.minimum(terms, window)


def _check_switching(latent_history, skill_labels, goal_table):
    latent_history = np.asarray(latent_history, dtype=float)
    skill_labels = np.asarray(skill_labels)
    goal_table = np.asarray(goal_table, dtype=float)
    if latent_history.ndim < 2:
        raise ValueError(f"latent_history must have shape (..., T, d), got {latent_history.shape}")
    if skill_labels.shape != latent_history.shape[:-1]:
        raise ValueError(
            f"skill_labels shape {skill_labels.shape} does not match latent_history (..., T, d) = "
            f"{latent_history.shape}: expected {latent_history.shape[:-1]}"
        )
    if not np.issubdtype(skill_labels.dtype, np.integer):
        raise ValueError(f"skill_labels must be integers, got dtype {skill_labels.dtype}")
    if goal_table.ndim != 2 or goal_table.shape[1] != latent_history.shape[-1]:
        raise ValueError(
            f"goal_table must have shape (n_skills, d={latent_history.shape[-1]}), got {goal_table.shape}"
        )
    if skill_labels.size and (skill_labels.min() < 0 or skill_labels.max() >= goal_table.shape[0]):
        raise ValueError(
            f"skill_labels must lie in [0, {goal_table.shape[0]}), got range "
            f"[{skill_labels.min()}, {skill_labels.max()}]"
        )
    return latent_history, skill_labels, goal_table


def switching_window_integral(latent_history: np.ndarray, skill_labels: np.ndarray,
                              goal_table: np.ndarray, window: int, reset: bool = True) -> np.ndarray:
    """The paper's window integrator along a sequence whose skill (hence goal) switches.

    ============== ==================== ==================================================
    argument       shape                meaning
    ============== ==================== ==================================================
    latent_history ``(..., T, d)``      latent states ``z_t``
    skill_labels   ``(..., T)`` int     active skill ``delta_t`` in ``[0, n_skills)``
    goal_table     ``(n_skills, d)``    goals ``G``; ``g_t = G[delta_t]``
    window         int >= 1             ``W``
    reset          bool                 restart the window at every switch
    returns        ``(..., T, d)``      ``i_t = (1/W) sum_{w<n_t} (g_t - z_{t-w})``
    ============== ==================== ==================================================

    ``n_t = min(W, steps since the last switch + 1)`` with ``reset``, ``min(W, t + 1)`` without.
    The *current* goal is compared with past latents (paper, Sec. III-C), so without a reset the
    first steps of a new skill integrate ``g_new - z_old`` over latents still near the old goal.
    With a constant label this equals :func:`window_integral`. Segment-wise cumulative sums, no
    loop over time.
    """
    window = _check_window(window)
    latent_history, skill_labels, goal_table = _check_switching(latent_history, skill_labels, goal_table)
    goals = goal_table[skill_labels]                                             # (..., T, d)
    terms = _switch_terms(skill_labels, window, reset)                           # (..., T)
    padded_csum = np.concatenate(
        [np.zeros_like(latent_history[..., :1, :]), np.cumsum(latent_history, axis=-2)], axis=-2
    )                                                                            # (..., T+1, d): sum of z_{<k}
    steps = np.arange(latent_history.shape[-2])
    first = np.broadcast_to((steps + 1 - terms)[..., None], latent_history.shape)  # oldest term's index
    latent_sum = padded_csum[..., 1:, :] - np.take_along_axis(padded_csum, first, axis=-2)
    return (terms[..., None] * goals - latent_sum) / window


def switching_leaky_integral(latent_history: np.ndarray, skill_labels: np.ndarray,
                             goal_table: np.ndarray, leak: float, reset: bool = True) -> np.ndarray:
    """The leaky integrator along a switching sequence; shapes as :func:`switching_window_integral`.

    ``i_t = (1 - lambda) sum_{k<n_t} lambda^k (g_t - z_{t-k})`` with ``n_t`` the steps since the
    last switch (``reset``) or since the start; with a constant label this is
    :func:`leaky_integral`. Computed from one filtered pass ``F_t = sum_{k<=t} lambda^{t-k} z_k``:
    the terms of the current segment are ``F_t - lambda^{n_t} F_{t-n_t}``, and the goal part sums
    to ``(1 - lambda^{n_t}) g_t`` (no loop over time).
    """
    from scipy.signal import lfilter

    leak = _check_leak(leak)
    latent_history, skill_labels, goal_table = _check_switching(latent_history, skill_labels, goal_table)
    goals = goal_table[skill_labels]
    terms = _switch_terms(skill_labels, None, reset)                             # (..., T)
    filtered = lfilter([1.0], [1.0, -leak], latent_history, axis=-2)            # F_t
    padded = np.concatenate([np.zeros_like(filtered[..., :1, :]), filtered], axis=-2)  # F_{k-1}
    steps = np.arange(latent_history.shape[-2])
    before = np.broadcast_to((steps + 1 - terms)[..., None], latent_history.shape)
    decay = (leak ** terms)[..., None]                                           # lambda^{n_t}
    segment_sum = filtered - decay * np.take_along_axis(padded, before, axis=-2)
    return (1.0 - decay) * goals - (1.0 - leak) * segment_sum


# ---------------------------------------------------------------------------------------------
# Integrators as discrete-time transfer functions (python-control, dt = 1 step)
# ---------------------------------------------------------------------------------------------

def window_integrator_tf(window: int, dt: float = 1):
    """The window average ``(1/W) sum_{w<W} q^{-w} = (q^{W-1} + ... + 1) / (W q^{W-1})``.

    An FIR filter: all poles at 0, DC gain 1, zeros at ``exp(2 pi j k / W)``, ``k = 1..W-1``
    (a frequency that fits a whole number of periods into the window averages to 0).
    """
    import control as ct

    window = _check_window(window)
    denominator = np.zeros(window)
    denominator[0] = 1.0
    return ct.tf(np.full(window, 1.0 / window), denominator, dt)


def leaky_integrator_tf(leak: float, dt: float = 1):
    """The leaky average ``(1 - lambda) q / (q - lambda)``: one pole at ``lambda``, DC gain 1."""
    import control as ct

    leak = _check_leak(leak)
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
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self.integrator == "window":
            _check_window(self.window)
        elif self.window is not None:
            raise ValueError(f"window={self.window!r} is only used by integrator='window', "
                             f"not {self.integrator!r}")
        if self.integrator == "leaky":
            _check_leak(self.leak)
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


def _require_stable(plant: LatentPlant, controller: LatentController) -> None:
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
    _require_stable(plant, controller)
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
    _require_stable(plant, controller)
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

    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 2:
        raise ValueError(f"steps must be an int >= 2, got {steps!r}")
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
    _check_switching(latent_history, skill_labels, goal_table)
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
    _check_switching(np.zeros((steps, latent_dim)), skill_labels, goal_table)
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
# Sweeps and figures for notebook 01 (each figure function returns a matplotlib Figure, not shown;
# :func:`latentpi_lite.experiments.notebook01.notebook01_figures` saves them)
# ---------------------------------------------------------------------------------------------

def _new_figure(width: float, height: float):
    from matplotlib.figure import Figure  # not pyplot: no global state, nothing shown twice

    return Figure(figsize=(width, height), layout="constrained")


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
