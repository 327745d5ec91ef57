"""The torch devices this machine can train on, and whether one computes bfloat16 natively.

Read by :class:`~latentpi_lite.core.train.TrainConfig` to check its ``device`` and resolve its
``precision``; the messages name the available devices.
"""

from __future__ import annotations

from pathlib import Path

import torch


def native_bf16(device: torch.device) -> bool:
    """Whether ``device`` computes bfloat16 natively: CUDA with bf16 support, or a CPU whose flags
    include ``amx_bf16`` or ``avx512_bf16`` (Linux ``/proc/cpuinfo``; elsewhere: no)."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    if device.type != "cpu":
        return False
    try:
        flags = Path("/proc/cpuinfo").read_text().split()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def available_devices() -> list[str]:
    """The torch devices this machine can train on: ``["cpu", "cuda:0", ...]``."""
    devices = ["cpu"] + [f"cuda:{index}" for index in range(torch.cuda.device_count())]
    if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        devices.append("mps")
    return devices


def check_device(name: str) -> torch.device:
    """``torch.device(name)`` if this machine has it, else ``ValueError`` naming it and the available ones."""
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as error:
        raise ValueError(f"TrainConfig.device {name!r} is not a torch device; available: "
                         f"{', '.join(available_devices())} (or 'auto')") from error
    if device.type == "cpu":
        return device
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count and (device.index is None or device.index < count):
            return device
        what = "no CUDA device" if not count else f"{count} CUDA device(s), cuda:0..cuda:{count - 1}"
    elif device.type == "mps":
        if "mps" in available_devices():
            return device
        what = "no MPS device"
    else:
        what = f"no support for {device.type!r} in this package"
    raise ValueError(f"TrainConfig.device {name!r} is not available: this machine has {what}; "
                     f"available: {', '.join(available_devices())} (or 'auto': CUDA when present, else cpu)")
