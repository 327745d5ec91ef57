"""Checks of the values that enter the package: settings, job fields, command-line numbers.

Part of the foundation (numpy only): every layer may use it. ``is_*`` answer a question;
``check_*`` raise ``ValueError`` naming the value, where the input enters.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np


def is_int(value: Any) -> bool:
    """Whether ``value`` is an int (Python or numpy), and not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def is_count(value: Any, minimum: int = 1) -> bool:
    """Whether ``value`` is an int (not a bool) of at least ``minimum``."""
    return is_int(value) and value >= minimum


def check_count(value: Any, what: str, minimum: int = 1) -> int:
    """``int(value)`` if it :func:`is_count`, else ValueError naming ``what`` and the value."""
    if not is_count(value, minimum):
        raise ValueError(f"{what} must be an int >= {minimum}, got {value!r}")
    return int(value)


def folder_argument(value: Any, what: str) -> Path:
    """``Path(value)`` for a folder argument (it need not exist yet); ValueError naming ``what``
    if ``value`` is None, empty or not a path, or names something that is not a folder."""
    if value is None or isinstance(value, bool) or not isinstance(value, (str, os.PathLike)) or not str(value).strip():
        raise ValueError(f"{what} must be a folder path, got {value!r}")
    path = Path(value)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} exists and is not a folder")
    return path


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real number (Python or numpy int or float), and not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
