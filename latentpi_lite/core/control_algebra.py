"""Linear head <=> P controller, and the integrator features on numpy latent sequences.

The paper's window integrals are computed by :func:`latentpi_lite.core.integrator.window_sums`,
the same windowed sum the model trains with (float64 here). ``latent_history (..., T, d)``
throughout. The control side of the paper is this module, the loops
(:mod:`latentpi_lite.core.control_loops`: integrator transfer functions, controllers, plants,
closed loops, simulation, sweeps) and their stability (:mod:`latentpi_lite.core.control_stability`).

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
"""

from __future__ import annotations

import numpy as np

from latentpi_lite import validate

# torch (for the window sums) and scipy.signal are imported inside the functions that need them,
# so importing the control side for its algebra stays light.


# ---------------------------------------------------------------------------------------------
# Linear head <=> P controller
# ---------------------------------------------------------------------------------------------

def p_from_linear(weight: np.ndarray, bias: np.ndarray, return_residual: bool = False,
                  rtol: float = 1e-10):
    """Rewrite a linear action head ``u = M z + b`` as a P controller ``u = K (g - z)``.

    (``M`` is the head's weight, which the paper calls ``W``; ``W`` is the window length here.)
    ``K = -M`` always; the goal solves ``K g = b``, i.e. ``-M g = b``, in the least-squares sense:
    ``g = -M^+ b`` (Moore-Penrose pseudo-inverse, the minimum-norm solution when ``M`` has a null
    space, i.e. when latent_dim > rank M). The rewrite is exact iff ``b`` lies in the range of ``M``
    (always so when ``M`` has full row rank, e.g. a generic ``M`` with action_dim <= latent_dim).
    Otherwise ``u = K (g - z) + r`` with the **residual** ``r = (I - M M^+) b``: the part of ``b``
    orthogonal to range(M), a constant action offset no goal can produce.

    =============== ================================= ==========================================
    argument        shape                             meaning
    =============== ================================= ==========================================
    weight          ``(..., action_dim, latent_dim)`` ``M`` (a stack of heads, e.g. one per skill)
    bias            ``(..., action_dim)``             ``b``
    return_residual bool                              also return ``r``
    rtol            float                             singular values below ``rtol * max`` count as 0
    returns         ``K (..., action_dim, latent_dim)``, ``g (..., latent_dim)``
                    [, ``r (..., action_dim)``]
    =============== ================================= ==========================================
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
    residual = bias - np.einsum("...ij,...j->...i", weight, -goal)   # b - M M^+ b
    return gain, goal, residual


def linear_from_p(gain: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linear head ``u = M z + b`` of a P controller ``u = K (g - z)``: ``M = -K``, ``b = K g``.

    ========= ================================= ========================
    argument  shape                             meaning
    ========= ================================= ========================
    gain      ``(..., action_dim, latent_dim)``  ``K``
    goal      ``(..., latent_dim)``              ``g``
    returns   ``M`` like ``gain``, ``b (..., action_dim)``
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
# Integrator features: the paper's window, the leaky alternative, per-skill (reset on switch)
# ---------------------------------------------------------------------------------------------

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

    The windowed sum of the errors ``g - z`` from :func:`~latentpi_lite.core.integrator.window_sums`
    (cumulative sums, no loop over time), divided by ``W``. Missing terms before the start of the
    sequence are dropped and the divisor stays ``W`` (the conventions above).
    """
    from latentpi_lite.core.integrator import window_sums

    window = validate.check_count(window, "window", 1)
    latent_history, goal = _check_history(latent_history, goal)
    error = goal[..., None, :] - latent_history                       # (..., T, d)
    error_sums, _ = window_sums(error, window)
    return error_sums / window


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

    leak = check_leak(leak)
    latent_history, goal = _check_history(latent_history, goal)
    error = goal[..., None, :] - latent_history
    return lfilter([1.0 - leak], [1.0, -leak], error, axis=-2)


def _switch_terms(skill_labels: np.ndarray, reset: bool) -> np.ndarray:
    """``n_t``: how many past latents enter step t's leaky integral, shape ``(..., T)``: the run
    length since the last switch (reset) or since the sequence start (no reset)."""
    steps = np.arange(skill_labels.shape[-1])
    if reset:
        is_segment_start = np.ones(skill_labels.shape, dtype=bool)
        is_segment_start[..., 1:] = skill_labels[..., 1:] != skill_labels[..., :-1]
        segment_start = np.maximum.accumulate(np.where(is_segment_start, steps, 0), axis=-1)
        return steps - segment_start + 1
    return np.broadcast_to(steps + 1, skill_labels.shape)


def check_switching(latent_history, skill_labels, goal_table):
    """A switching loop's inputs as arrays: ``latent_history (T, d)``, ``skill_labels (T,)`` ints in
    ``goal_table``'s rows, ``goal_table (C, d)``; ValueError naming the first bad one."""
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
    With a constant label this equals :func:`window_integral` up to rounding. ``sum z`` and ``n_t``
    come from :func:`~latentpi_lite.core.integrator.window_sums` (restarting at switches), then
    ``i_t = (n_t g_t - sum z) / W``, the model's form.
    """
    from latentpi_lite.core.integrator import switch_starts, window_sums

    window = validate.check_count(window, "window", 1)
    latent_history, skill_labels, goal_table = check_switching(latent_history, skill_labels, goal_table)
    goals = goal_table[skill_labels]                                             # (..., T, d)
    starts = switch_starts(skill_labels) if reset else None
    latent_sum, terms = window_sums(latent_history, window, starts=starts)       # (..., T, d), (..., T)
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

    leak = check_leak(leak)
    latent_history, skill_labels, goal_table = check_switching(latent_history, skill_labels, goal_table)
    goals = goal_table[skill_labels]
    terms = _switch_terms(skill_labels, reset)                             # (..., T)
    filtered = lfilter([1.0], [1.0, -leak], latent_history, axis=-2)            # F_t
    padded = np.concatenate([np.zeros_like(filtered[..., :1, :]), filtered], axis=-2)  # F_{k-1}
    steps = np.arange(latent_history.shape[-2])
    before = np.broadcast_to((steps + 1 - terms)[..., None], latent_history.shape)
    decay = (leak ** terms)[..., None]                                           # lambda^{n_t}
    segment_sum = filtered - decay * np.take_along_axis(padded, before, axis=-2)
    return (1.0 - decay) * goals - (1.0 - leak) * segment_sum


# ---------------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------------

def check_leak(leak) -> float:
    """``float(leak)`` for a leaky integrator's leak in [0, 1), else ValueError naming it."""
    if not validate.is_number(leak):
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
