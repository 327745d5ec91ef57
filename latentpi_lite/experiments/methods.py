"""The method registry: one entry per compared method, the one place its name maps to anything.

A method's ``name`` (``"latent_pi"``) is what sweep jobs, result records and the report use; the
entry says which model head implements it
(:attr:`latentpi_lite.core.model_config.ModelConfig.head`), how tables, curves and pages label
it, and which FetchPush settings it ignores (left out of its jobs'
params, so changing one re-runs only the methods that read it).

======================= ========= =========== ======================== ============================
name                    head      label       paper row                C in Tables Ib / IIb
======================= ========= =========== ======================== ============================
``bc``                  ``bc``    BC          BC                       none (no skills)
``mdn``                 ``mdn``   MDN         MDN                      10
``latent_p``            ``p``     latent P    Latent P controllers     20
``latent_pi``           ``pi``    latent PI   Latent PI controllers    20
======================= ========= =========== ======================== ============================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

#: FetchPush settings only the ELBO-trained latent heads read (decoder, ELBO samples and weights).
_LATENT_ONLY = ("decoder_hidden", "n_latent_samples", "kl_latent_weight", "action_weight")


@dataclass(frozen=True)
class Method:
    """One compared method."""

    name: str                         # job.method, the key of records, tables and the report
    head: str                         # ModelConfig.head that implements it: "bc", "mdn", "p", "pi"
    label: str                        # curve, legend and report label: "latent PI"
    paper_row: str                    # the paper's table row label, without its "(C)" suffix
    reported_n_skills: int | None     # the C at which the paper reports it in Tables Ib / IIb; None: no skills
    unused_settings: tuple[str, ...]  # FetchPushSettings fields it ignores (not in its jobs' params)

    @property
    def has_skills(self) -> bool:
        """False for BC (one Gaussian head, ``n_skills`` is None in its jobs)."""
        return self.reported_n_skills is not None

    def uses(self, setting: str) -> bool:
        """Whether the method's FetchPush jobs read ``setting`` (a FetchPushSettings field)."""
        return setting not in self.unused_settings


#: name -> Method, in the paper's row order (BC, MDN, latent P, latent PI).
METHODS: dict[str, Method] = {method.name: method for method in (
    Method("bc", "bc", "BC", "BC", None,
           ("integral_window", "action_std_floor", "window_reset_in_training", "select_by", *_LATENT_ONLY)),
    Method("mdn", "mdn", "MDN", "MDN", 10,
           ("integral_window", "window_reset_in_training", "select_by", *_LATENT_ONLY)),
    Method("latent_p", "p", "latent P", "Latent P controllers", 20,
           ("integral_window", "window_reset_in_training")),
    Method("latent_pi", "pi", "latent PI", "Latent PI controllers", 20, ()),
)}

#: name -> label, e.g. ``"latent_pi" -> "latent PI"`` (the report's and the curves' labels).
LABELS: dict[str, str] = {name: method.label for name, method in METHODS.items()}


def get(name: str) -> Method:
    """The entry of method ``name``; ValueError listing the known names otherwise."""
    if name not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {name!r}")
    return METHODS[name]


def by_head(head: str) -> Method:
    """The method a model head implements (``"pi"`` -> latent PI); ValueError otherwise."""
    for method in METHODS.values():
        if method.head == head:
            return method
    raise ValueError(f"head must be one of {sorted(m.head for m in METHODS.values())}, got {head!r}")


def heads(names: Iterable[str]) -> dict[str, str]:
    """``{name: head}`` for ``names``, in their order."""
    return {name: get(name).head for name in names}


def labels(names: Iterable[str]) -> dict[str, str]:
    """``{name: label}`` for ``names``, in their order."""
    return {name: get(name).label for name in names}
