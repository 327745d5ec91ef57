"""Input checks where data enters the model: numbers, shapes, masks, finiteness.

Each raises ``ValueError`` naming the offending shape or value (torch itself would raise a
``TypeError`` about numpy dtypes, or fail deep inside a layer).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def as_float_tensor(name: str, value: Any, device: torch.device | None = None) -> torch.Tensor:
    """``value`` (numpy, tensor or nested lists of numbers) as float32 on ``device``.

    Strings, objects, bools, complex numbers and ragged lists raise ``ValueError`` naming ``name``
    (torch itself would raise a ``TypeError`` about numpy dtypes).
    """
    if not isinstance(value, torch.Tensor):
        try:
            value = np.asarray(value)
        except ValueError as error:                                    # ragged nested lists
            raise ValueError(f"{name} must be an array of numbers, got {type(value).__name__}: {error}") from error
        if value.dtype.kind not in "iuf":
            raise ValueError(f"{name} must hold numbers (ints or floats), got dtype {value.dtype}")
    tensor = torch.as_tensor(value)
    if tensor.dtype == torch.bool or tensor.is_complex():
        raise ValueError(f"{name} must hold numbers (ints or floats), got dtype {tensor.dtype}")
    return tensor.to(dtype=torch.float32, device=device)


def check_sequences(obs: Any, actions: Any, mask: Any, obs_dim: int, act_dim: int,
                    device: torch.device | None = None
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Validate a batch of padded sequences and return float32/bool tensors on ``device``.

    ======= ================== ============================================================
    obs     ``(B, T, obs_dim)`` finite numbers on the real steps
    actions ``(B, T, act_dim)`` finite numbers on the real steps
    mask    ``(B, T)``          bool (or 0/1), True on real steps; every sequence has one
    ======= ================== ============================================================

    Raises ``ValueError`` naming the offending shape or value. Padded steps may hold anything
    (NaN included): they are zeroed here so they cannot leak into sums.
    """
    obs = as_float_tensor("obs", obs, device)
    actions = as_float_tensor("actions", actions, device)
    mask = torch.as_tensor(mask, device=device)
    if obs.ndim != 3 or obs.shape[-1] != obs_dim:
        raise ValueError(f"obs must have shape (B, T, obs_dim={obs_dim}), got {tuple(obs.shape)}")
    if actions.ndim != 3 or actions.shape[-1] != act_dim:
        raise ValueError(f"actions must have shape (B, T, act_dim={act_dim}), got {tuple(actions.shape)}")
    if actions.shape[:2] != obs.shape[:2]:
        raise ValueError(f"actions (B, T) = {tuple(actions.shape[:2])} does not match obs (B, T) = "
                         f"{tuple(obs.shape[:2])}")
    if mask.shape != obs.shape[:2]:
        raise ValueError(f"mask must have shape (B, T) = {tuple(obs.shape[:2])}, got {tuple(mask.shape)}")
    if mask.dtype != torch.bool:
        if mask.is_floating_point() or not bool(((mask == 0) | (mask == 1)).all()):
            raise ValueError(f"mask must be bool (or 0/1 ints), got dtype {mask.dtype}")
        mask = mask.bool()
    if obs.shape[0] == 0 or obs.shape[1] == 0:
        raise ValueError(f"need at least one sequence and one step, got obs shape {tuple(obs.shape)}")
    empty = (~mask.any(dim=1)).nonzero().flatten()
    if len(empty):
        raise ValueError(f"sequences {empty[:10].tolist()} have no valid step in mask")
    for name, tensor in (("obs", obs), ("actions", actions)):
        bad = ~torch.isfinite(tensor) & mask[..., None]
        if bool(bad.any()):
            b, t, k = bad.nonzero()[0].tolist()
            raise ValueError(f"{name} has a non-finite value {tensor[b, t, k].item()} at "
                             f"[sequence {b}, step {t}, dim {k}] (a valid step)")
    obs = torch.where(mask[..., None], obs, torch.zeros((), device=obs.device))
    actions = torch.where(mask[..., None], actions, torch.zeros((), device=actions.device))
    return obs, actions, mask

