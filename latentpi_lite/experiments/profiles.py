"""Profiles as data: a full-profile config value and, per profile, the fields it overrides.

An experiment defines its config once, as a frozen dataclass whose defaults are the full
profile, and a table ``{"quick": {"field": value, "part.field": value}, "full": {}}`` of overrides.
:func:`resolve` applies one profile's overrides (dotted names reach into nested dataclasses), so
the profile is chosen once, at the entry point, and everything below receives a resolved value.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

PROFILES = ("quick", "full", "paper")   # config.PROFILE_NAMES; "paper" = full unless it overrides

C = TypeVar("C")


def resolve(config: C, overrides: Mapping[str, Mapping[str, Any]], profile: str) -> C:
    """``config`` with ``overrides[profile]`` applied; an unknown profile or field is a ValueError."""
    if profile not in PROFILES:
        raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")
    unknown = set(overrides) - set(PROFILES)
    if unknown:
        raise ValueError(f"overrides name unknown profiles {sorted(unknown)}; profiles are {PROFILES}")
    return replace_fields(config, overrides.get(profile, {}))


def replace_fields(config: C, changes: Mapping[str, Any]) -> C:
    """``dataclasses.replace`` with dotted names (``"train.max_epochs"``) for nested dataclasses."""
    if not dataclasses.is_dataclass(config):
        raise ValueError(f"expected a dataclass instance, got {type(config).__name__}")
    direct: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    names = {field.name for field in dataclasses.fields(config)}
    for name, value in changes.items():
        head, _, rest = name.partition(".")
        if head not in names:
            raise ValueError(f"{type(config).__name__} has no field {head!r} (from override {name!r}); "
                             f"fields: {', '.join(sorted(names))}")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    for head, inner in nested.items():
        direct[head] = replace_fields(direct.get(head, getattr(config, head)), inner)
    return dataclasses.replace(config, **direct)
