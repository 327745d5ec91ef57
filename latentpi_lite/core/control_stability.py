"""Stability limits and step-response numbers of the latent loops (notebook 01, Sec. 3).

The Jury test decides stability from the characteristic polynomial's coefficients alone (no
roots); :func:`ki_stability_limit` finds with it the largest integral gain a loop tolerates, and
:func:`step_metrics` measures a goal step's overshoot and settling time. SISO, ``dt = 1`` step
(conventions: :mod:`latentpi_lite.core.control_algebra`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from latentpi_lite.core.control_loops import (LatentController, LatentPlant, require_stable,
                                              characteristic_polynomial, simulate_loop)


def jury_stable(coefficients) -> bool:
    """True iff every root of the polynomial lies strictly inside the unit circle.

    ``coefficients``: descending powers, ``a_n q^n + ... + a_0`` (leading zeros ignored). The Jury
    test in its recursive (Schur-Cohn) form: stable iff ``|a_0| < |a_n|`` and the polynomial
    ``(a_n p(q) - a_0 p*(q)) / q`` of degree ``n - 1`` is stable, where ``p*`` has the coefficients
    reversed; each reduced polynomial is one pair of rows of Jury's table. For ``n = 2``
    (``q^2 + a_1 q + a_0``) this is the textbook triple ``|a_0| < 1``, ``1 + a_1 + a_0 > 0``,
    ``1 - a_1 + a_0 > 0``.
    """
    polynomial = np.trim_zeros(np.asarray(coefficients, dtype=float).reshape(-1), "f")
    if polynomial.size == 0 or not np.all(np.isfinite(polynomial)):
        raise ValueError(f"coefficients must be finite and not all zero, got {coefficients!r}")
    while polynomial.size > 1:
        polynomial = polynomial / polynomial[0]             # monic: same roots, no overflow
        constant = polynomial[-1]
        if not abs(constant) < 1.0:
            return False
        polynomial = (polynomial - constant * polynomial[::-1])[:-1]          # its constant term is 0
    return True


def ki_stability_limit(plant: LatentPlant, controller: LatentController, ki_max: float = 100.0,
                       rtol: float = 1e-10) -> float:
    """The first ``K_I > 0`` at which the loop stops being stable, all else as in ``controller``.

    Only ``controller.ki`` is varied. The loop is checked by :func:`jury_stable` on a geometric grid
    of ``K_I`` from ``1e-6 ki_max`` to ``ki_max``; the first unstable grid point is then located by
    bisection to ``rtol``. Returns ``inf`` if the loop is stable on the whole grid and ``0.0`` if it
    is unstable already at the grid's first point. (Every loop of notebook 01 is stable on one
    interval ``0 < K_I < limit``; a loop that regained stability above the limit would not be seen.)
    """
    if controller.integrator == "none":
        raise ValueError("ki_stability_limit needs a controller with an integrator (window, leaky or true)")
    if not (math.isfinite(ki_max) and ki_max > 0):
        raise ValueError(f"ki_max must be a finite positive number, got {ki_max!r}")

    def stable(ki: float) -> bool:
        return jury_stable(characteristic_polynomial(plant, dataclasses.replace(controller, ki=float(ki))))

    grid = np.geomspace(1e-6 * ki_max, ki_max, 400)
    unstable = [index for index, ki in enumerate(grid) if not stable(ki)][:1]
    if not unstable:
        return math.inf
    if unstable[0] == 0:
        return 0.0
    low, high = grid[unstable[0] - 1], grid[unstable[0]]
    while high - low > rtol * high:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if stable(middle) else (low, middle)
    return float(0.5 * (low + high))


class StepMetrics(NamedTuple):
    """A unit goal step's response (goal 1 from ``t = 0``, zero state, no disturbance)."""

    final: float               # z_inf = T(1), the closed-loop DC gain (1 when C(1) P(1) = inf)
    peak: float                # max_t z_t over the simulated steps
    overshoot: float           # (peak - final) / final, 0 if the response never passes z_inf
    settling_step: int | None  # first t with |z_s - z_inf| <= band |z_inf| for all s >= t; None if not within `steps`


def step_metrics(plant: LatentPlant, controller: LatentController, steps: int,
                 band: float = 0.02) -> StepMetrics:
    """Overshoot and settling time (``band`` = 2 % of the final value) of a unit goal step.

    The final value is the closed form ``T(1) = C(1) P(1) / (1 + C(1) P(1))``, not the last
    simulated step, so a slow response that has not arrived within ``steps`` shows as
    ``settling_step=None``. Raises ValueError if the loop is unstable.
    """
    require_stable(plant, controller)
    if not 0.0 < band < 1.0:
        raise ValueError(f"band must be in (0, 1), got {band!r}")
    loop_dc = controller.dc_gain() * plant.dc_gain()
    final = 1.0 if math.isinf(loop_dc) else loop_dc / (1.0 + loop_dc)
    latent = simulate_loop(plant, controller, steps, goal=1.0).latent
    outside = np.flatnonzero(np.abs(latent - final) > band * abs(final))
    settling = 0 if outside.size == 0 else int(outside[-1]) + 1
    peak = float(latent.max())
    return StepMetrics(final=float(final), peak=peak, overshoot=max(0.0, (peak - final) / final),
                       settling_step=settling if settling < steps else None)
