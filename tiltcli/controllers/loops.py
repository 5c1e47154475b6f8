"""Characteristic polynomials and closed-form Routh conditions of the ideal loops of Eq. (10).

Kirst & Wang choose the PID gains of the altitude, speed and pitch loops so that the ideal
error dynamics

    e''(t) = -K_P e(t) - K_I int e(t) dt - K_D e'(t)

are autonomously stable (section 5.10, Table 2). This module gives their characteristic
polynomials (:func:`ideal_loop_polynomial`), the closed-form Routh-Hurwitz conditions they
reduce to (:func:`closed_form_condition`) and how far each gain can be scaled before the
loop is lost (:func:`gain_margins`), all exact.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from tiltcli.controllers.exact import ZERO, magnitude, to_float
from tiltcli.controllers.routh_table import DEFAULT_RTOL, FloatArray, RouthError

__all__ = ["LOOPS", "closed_form_condition", "gain_margins", "ideal_loop_polynomial"]

LOOPS = ("altitude", "speed", "pitch")
"""Loop names accepted by the ideal-loop functions."""


def _check_loop(loop: str, kp: float, ki: float, kd: float) -> None:
    if loop not in LOOPS:
        raise ValueError(f"unknown loop {loop!r}: expected one of {', '.join(LOOPS)}")
    for name, gain in (("kp", kp), ("ki", ki), ("kd", kd)):
        if not math.isfinite(gain):
            raise RouthError(f"gain {name} is not finite: {gain}")


def ideal_loop_polynomial(loop: str, kp: float, ki: float, kd: float) -> FloatArray:
    """Characteristic polynomial of one ideal error loop (Eq. 10), highest power first.

    Parameters
    ----------
    loop : {"altitude", "speed", "pitch"}
        Altitude and pitch use Eq. (10) as printed, ``e''' + K_D e'' + K_P e' + K_I e = 0``
        after differentiating once: ``s^3 + K_D s^2 + K_P s + K_I``. The speed error is
        first order (section 5.8, "an alternative form"): PID on the speed with the
        derivative acting on the measured acceleration gives
        ``(1 + K_D) e'' + K_P e' + K_I e = 0``: ``(1 + K_D) s^2 + K_P s + K_I``.
    kp, ki, kd : float
        Proportional, integral and derivative gains.

    Returns
    -------
    numpy.ndarray
        Coefficients ``[1, K_D, K_P, K_I]`` or ``[1 + K_D, K_P, K_I]``.

    Raises
    ------
    ValueError
        Unknown ``loop``.
    RouthError
        Non-finite gain, or ``K_D = -1`` on the speed loop (the inertia is cancelled
        and the loop equation degenerates).
    """
    _check_loop(loop, kp, ki, kd)
    if loop == "speed":
        if 1.0 + kd == 0.0:
            raise RouthError(
                "speed loop with K_D = -1: 1 + K_D = 0, the error equation is degenerate"
            )
        return np.array([1.0 + kd, kp, ki], dtype=float)
    return np.array([1.0, kd, kp, ki], dtype=float)


def _cubic_product_relation(kp: float, ki: float, kd: float, rtol: float) -> int:
    """Sign of ``K_D K_P - K_I``; zero within ``rtol``, as :func:`routh_array` decides.

    The cubic is within a coefficient-wise ``rtol`` of its boundary polynomial
    ``(K_D s^2 + K_I)(s / K_D + 1)`` when ``|K_P - K_I / K_D| <= rtol |K_P|``, i.e.
    ``|K_D K_P - K_I| <= rtol |K_D K_P|`` (exact arithmetic).
    """
    product = Fraction(kd) * Fraction(kp)
    difference = product - Fraction(ki)
    if difference == 0 or magnitude(difference) <= rtol * magnitude(product):
        return 0
    return 1 if difference > 0 else -1


def _relation(value: float) -> str:
    return ">" if value > 0.0 else ("=" if value == 0.0 else "<")


def closed_form_condition(
    loop: str, kp: float, ki: float, kd: float, *, rtol: float = DEFAULT_RTOL
) -> tuple[bool, str]:
    """Closed-form Routh-Hurwitz verdict for one ideal loop (Eq. 10, section 5.10).

    Parameters
    ----------
    loop : {"altitude", "speed", "pitch"}
        See :func:`ideal_loop_polynomial`.
    kp, ki, kd : float
        Gains.
    rtol : float, optional
        Relative band within which ``K_D K_P = K_I`` counts as equality (the stability
        boundary), the same decision as :func:`routh_array` takes.

    Returns
    -------
    stable : bool
        Whether all roots of the ideal loop are strictly in the left half plane.
    condition : str
        The condition with numbers, e.g.
        ``"K_D = 0.7 > 0, K_P = 0.07 > 0, K_I = 0.003 > 0 and K_D K_P = 0.049 > K_I = 0.003"``.

    Notes
    -----
    Cubic ``s^3 + K_D s^2 + K_P s + K_I``: stable iff ``K_D, K_P, K_I > 0`` and
    ``K_D K_P > K_I`` (the ``s^1`` row of its Routh table is ``(K_D K_P - K_I) / K_D``).
    At ``K_D K_P = K_I`` it has roots ``+-j sqrt(K_P)``. Quadratic
    ``(1 + K_D) s^2 + K_P s + K_I``: stable iff all three coefficients have the same
    strict sign; for ``K_D > -1`` that is ``K_P > 0`` and ``K_I > 0``.
    """
    _check_loop(loop, kp, ki, kd)
    if loop == "speed":
        lead = 1.0 + kd
        if lead == 0.0:
            return False, "1 + K_D = 0: the speed error equation is degenerate (not stable)"
        orientation = 1.0 if lead > 0.0 else -1.0
        parts = [
            f"1 + K_D = {lead:.4g} {_relation(lead)} 0",
            f"K_P = {kp:.4g} {_relation(kp)} 0",
            f"K_I = {ki:.4g} {_relation(ki)} 0",
        ]
        stable = all(orientation * value > 0.0 for value in (lead, kp, ki))
        text = ", ".join(parts)
        if orientation < 0.0:
            text += " (stable only if all three are negative)"
        return stable, text
    relation = _cubic_product_relation(kp, ki, kd, rtol)
    symbol = {1: ">", 0: "=", -1: "<"}[relation]
    text = (
        f"K_D = {kd:.4g} {_relation(kd)} 0, K_P = {kp:.4g} {_relation(kp)} 0, "
        f"K_I = {ki:.4g} {_relation(ki)} 0 and K_D K_P = {kd * kp:.4g} {symbol} K_I = {ki:.4g}"
    )
    stable = kd > 0.0 and kp > 0.0 and ki > 0.0 and relation > 0
    return stable, text


def _stability_constraints(
    loop: str, kp: Fraction, ki: Fraction, kd: Fraction
) -> list[list[Fraction]]:
    """Alternative sets of quantities that must all be > 0 for the ideal loop to be stable.

    Each quantity is affine in every single gain, which :func:`gain_margins` relies on.
    """
    if loop == "speed":
        coefficients = [1 + kd, kp, ki]
        return [coefficients, [-value for value in coefficients]]
    return [[kd, kp, ki, kd * kp - ki]]


def _factor_interval(
    loop: str, gains: dict[str, Fraction], name: str
) -> tuple[Fraction, Fraction | None] | None:
    """Open interval of positive factors on ``gains[name]`` keeping the loop stable.

    Returns ``(low, high)`` with ``high = None`` for no upper bound, or ``None`` if empty.
    Every constraint is ``q(f) = q(0) + (q(1) - q(0)) f > 0``, exact in fractions.
    """

    def constraints_at(factor: int) -> list[list[Fraction]]:
        scaled = dict(gains)
        scaled[name] = gains[name] * factor
        return _stability_constraints(loop, scaled["kp"], scaled["ki"], scaled["kd"])

    for branch_zero, branch_one in zip(constraints_at(0), constraints_at(1), strict=True):
        low: Fraction = ZERO
        high: Fraction | None = None
        feasible = True
        for offset, value_one in zip(branch_zero, branch_one, strict=True):
            slope = value_one - offset
            if slope > 0:
                low = max(low, -offset / slope)
            elif slope < 0:
                high = -offset / slope if high is None else min(high, -offset / slope)
            elif offset <= 0:
                feasible = False
        if feasible and (high is None or low < high):
            return low, high
    return None


def gain_margins(loop: str, kp: float, ki: float, kd: float) -> dict[str, dict[str, float | None]]:
    """Factors by which each gain alone can be scaled while the ideal loop stays stable.

    Parameters
    ----------
    loop, kp, ki, kd
        The loop and its gains, as for :func:`closed_form_condition`.

    Returns
    -------
    dict
        ``{"kp": {"min_factor": lo, "max_factor": hi}, "ki": {...}, "kd": {...}}``: scaling
        that gain by any ``f`` in the *open* interval ``(lo, hi)``, the other two fixed,
        gives a stable loop; at the ends it is marginal or degenerate. Only positive
        factors are considered (scaling keeps a gain's sign), so ``lo = 0.0`` means "any
        positive reduction" and ``hi = inf`` means "no upper bound". Both are ``None``
        when no positive factor gives a stable loop. If ``1`` is outside ``(lo, hi)`` the
        current gains are unstable and the interval says how to fix that one gain. The
        bounds are computed exactly and rounded to float once (a bound beyond the float
        range shows as ``inf``).

    Notes
    -----
    For the cubic loops with stable gains (Eq. 10, section 5.10): ``K_I`` may grow by
    ``K_D K_P / K_I`` and shrink arbitrarily; ``K_P`` and ``K_D`` may each shrink to
    ``K_I / (K_D K_P)`` and grow arbitrarily. For the speed loop with ``K_P, K_I > 0``
    every gain is unbounded except a negative ``K_D``, limited to ``1 / |K_D|``.
    """
    _check_loop(loop, kp, ki, kd)
    gains = {"kp": Fraction(kp), "ki": Fraction(ki), "kd": Fraction(kd)}
    margins: dict[str, dict[str, float | None]] = {}
    for name in gains:
        interval = _factor_interval(loop, gains, name)
        if interval is None:
            margins[name] = {"min_factor": None, "max_factor": None}
        else:
            low, high = interval
            margins[name] = {
                "min_factor": to_float(low),
                "max_factor": math.inf if high is None else to_float(high),
            }
    return margins
