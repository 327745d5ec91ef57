"""Control-theory side of the paper: linear head <=> P controller, the finite-window integrator.

Conventions shared with :mod:`latentpi_lite.model` (so the notebook's algebra is the model's):

* A linear action head ``u = W z + b`` with ``W`` of shape ``(action_dim, latent_dim)``.
* The paper's integrator feature ``i_t = (1/W) sum_{w=0}^{W-1} (g - z_{t-w})``.
  At the start of a sequence (or right after a skill switch, which resets the window) fewer than
  ``W`` past latents exist; the missing terms are **dropped, and the sum is still divided by W**.
  This is a causal FIR filter ``(1/W) sum_w q^{-w}`` on the error ``e_t = g - z_t`` started from
  zero state, so a reset is exactly "set the filter state to zero", and the python-control
  transfer function of the integrator describes it with no special case at the boundary.
"""

from __future__ import annotations

import numpy as np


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
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be an int >= 1, got {window!r}")
    latent_history = np.asarray(latent_history, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if latent_history.ndim < 2:
        raise ValueError(f"latent_history must have shape (..., T, d), got {latent_history.shape}")
    if goal.shape[-1:] != latent_history.shape[-1:]:
        raise ValueError(
            f"goal last dim {goal.shape} does not match latent_history (..., T, d) = {latent_history.shape}"
        )
    error = goal[..., None, :] - latent_history                       # (..., T, d)
    csum = np.cumsum(error, axis=-2)
    lagged = np.zeros_like(csum)
    if window < csum.shape[-2]:
        lagged[..., window:, :] = csum[..., :-window, :]              # sum up to t - W
    return (csum - lagged) / window
