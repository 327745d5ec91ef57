"""The paper's finite-window integrator (Sec. III-A's i_t; Eq. 6 weights it by W K_I): the one
implementation behind training, the policy and control.

For an error ``e_s = g - z_s`` the integrator feature at step ``t`` is::

    i_t = (1/W) sum_{s in window(t)} (g - z_s),
    window(t) = {s : max(t - W + 1, last restart <= t) <= s <= t, s a valid step}

Terms before the sequence start or before a restart (a skill switch) are dropped and the divisor
stays ``W``: a causal FIR filter started from zero state, so a restart is "empty the filter".
Everything reduces to the windowed sum of latents and its count, ``i_t = (count_t g - sum_t) / W``
(:func:`integral_feature`). The sum has two forms:

======================= ================================ ========================================
form                    callers                          how
======================= ================================ ========================================
:func:`window_sums`     the ELBO and ``predict`` of the   whole sequences at once: cumulative sums,
                        model; ``control``'s numpy        ``csum[t+1] - csum[first_t]``, no Python
                        integrals (float64)               loop over time
:class:`RollingWindow`  :class:`~latentpi_lite.core.      one step at a time for ``B`` streams: a
                        policy.SkillPolicy`               buffer of the last ``W`` values, summed
======================= ================================ ========================================

Both give the same sums and counts up to float rounding (``tests/test_integrator.py`` checks them
against each other and a brute-force loop); each keeps the exact float operations its callers
were trained and evaluated with (why: docs/decisions.md, 'Core').
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from latentpi_lite import validate


def check_window(window: Any) -> int:
    """``window`` as an int ``W >= 1``, else ``ValueError`` naming it."""
    validate.check_count(window, "window", 1)
    return int(window)


def switch_starts(skill: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Where a window restarts: ``skill (..., T)`` int labels -> ``(..., T)`` bool, True at every
    step whose label differs from the previous step's (step 0 is False; it is always a start)."""
    if isinstance(skill, np.ndarray):
        starts = np.zeros(skill.shape, dtype=bool)
    else:
        starts = torch.zeros_like(skill, dtype=torch.bool)
    starts[..., 1:] = skill[..., 1:] != skill[..., :-1]
    return starts


def window_sums(values: torch.Tensor | np.ndarray, window: int,
                valid: torch.Tensor | np.ndarray | None = None,
                starts: torch.Tensor | np.ndarray | None = None) -> tuple[Any, Any]:
    """Sums and counts of the last ``window`` entries of every step, by cumulative sums.

    ====== ================ ==========================================================================
    values ``(..., T, d)``  e.g. latents ``z``
    valid  ``(..., T)``     optional bool; invalid steps contribute nothing (padding)
    starts ``(..., T)``     optional bool; True where the window restarts (a reset: nothing before
                            that step counts). The sequence start is always a start.
    sums   ``(..., T, d)``  ``sum_{s in window(t)} values_s``, ``window(t) = {s : max(t-W+1, last
                            start <= t) <= s <= t, valid_s}``
    counts ``(..., T)``     ``|window(t)|`` as float
    ====== ================ ==========================================================================

    ``valid`` and ``starts`` broadcast against ``values.shape[:-1]`` (e.g. ``(B, T)`` against latent
    samples ``(S, B, T, d)``). No Python loop over time: ``csum[t+1] - csum[lo_t]``. Tensors in,
    tensors out (same device and dtype); numpy arrays in, numpy arrays out (computed by torch on the
    CPU in the arrays' dtype).
    """
    if isinstance(values, np.ndarray):
        def tensor(array):
            return None if array is None else torch.from_numpy(np.ascontiguousarray(array))

        sums, counts = window_sums(tensor(values), window, tensor(valid), tensor(starts))
        return sums.numpy(), counts.numpy()
    window = check_window(window)
    if values.ndim < 2:
        raise ValueError(f"values must have shape (..., T, d), got {tuple(values.shape)}")
    lead, n_steps = values.shape[:-1], values.shape[-2]
    ones = torch.ones(lead, dtype=values.dtype, device=values.device)
    if valid is not None:
        valid_f = valid.to(values.dtype).expand(lead)
        values = values * valid_f[..., None]
        ones = ones * valid_f
    zero = torch.zeros(*lead[:-1], 1, values.shape[-1], dtype=values.dtype, device=values.device)
    csum = torch.cat([zero, values.cumsum(dim=-2)], dim=-2)             # (..., T+1, d); csum[k] = sum_{s<k}
    ccount = torch.cat([zero[..., 0], ones.cumsum(dim=-1)], dim=-1)      # (..., T+1)
    steps = torch.arange(n_steps, device=values.device)
    first = (steps - window + 1).clamp(min=0).expand(lead)               # first step inside the window
    if starts is not None:
        start_index = torch.where(starts.expand(lead), steps, torch.zeros_like(steps))
        first = torch.maximum(first, start_index.cummax(dim=-1).values)
    first = first.contiguous()
    sums = csum[..., 1:, :] - torch.gather(csum, -2, first[..., None].expand(*lead, values.shape[-1]))
    counts = ccount[..., 1:] - torch.gather(ccount, -1, first)
    return sums, counts


def integral_feature(goals: torch.Tensor, latent_sums: torch.Tensor, counts: torch.Tensor,
                     window: int) -> torch.Tensor:
    """The paper's ``i_t(delta) = (1/W) sum_{w<W} (g_delta - z_{t-w})`` for every skill.

    ``goals (C, d)``, ``latent_sums (..., T, d)`` and ``counts (..., T)`` from :func:`window_sums`
    -> ``(..., T, C, d)``. (The model's PI head uses the algebraically equal
    ``K_I (count g - sum z)`` without materialising this tensor.)
    """
    return (counts[..., None, None] * goals - latent_sums[..., None, :]) / window


class RollingWindow:
    """The step-wise form of :func:`window_sums` for ``B`` parallel streams.

    Holds the last ``W`` values of each stream, ``buffer (B, W, d)`` (oldest first, zeros where
    fewer than ``W`` were pushed since the last restart), and ``count (B,)``. ``restart(where)``
    empties the streams where ``where (B,)`` is True; ``push(values (B, d))`` appends one step and
    returns ``sums (B, d)`` and ``counts (B,)`` of the window ending at it -- what
    ``window_sums(stream, W, starts=restarts)`` gives at that step. ``dtype`` None: torch's default.
    """

    def __init__(self, batch_size: int, window: int, dim: int, device: torch.device | None = None,
                 dtype: torch.dtype | None = None) -> None:
        self.window = check_window(window)
        self.buffer = torch.zeros(batch_size, self.window, dim, device=device, dtype=dtype)
        self.count = torch.zeros(batch_size, device=device, dtype=dtype)

    def restart(self, where: torch.Tensor) -> None:
        """Empty the windows of the streams where ``where (B,)`` bool is True."""
        self.buffer = torch.where(where[:, None, None], torch.zeros_like(self.buffer), self.buffer)
        self.count = torch.where(where, torch.zeros_like(self.count), self.count)

    def push(self, values: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Append ``values (B, d)``; return the window's ``sums (B, d)`` and ``counts (B,)``."""
        self.buffer = torch.cat([self.buffer[:, 1:], values[:, None]], dim=1)
        self.count = (self.count + 1).clamp(max=self.window)
        return self.buffer.sum(1), self.count
