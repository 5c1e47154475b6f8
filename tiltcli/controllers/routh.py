"""Routh-Hurwitz criterion and the ideal error loops of Eq. (10): the public API.

This is the pure, model-independent core of ``tiltcli tune-check``. Kirst & Wang choose
every PID gain set so that the *ideal* error dynamics of Eq. (10),

    e''(t) = -K_P e(t) - K_I int e(t) dt - K_D e'(t),

are autonomously stable, checking this with a Routh table (section 5.10, Table 2). This
module gathers, under their historical import path,

* :func:`routh_array`, :class:`RouthResult`, :func:`format_routh`, :class:`RouthError`,
  :data:`DEFAULT_RTOL`: the Routh-Hurwitz table of a real polynomial of any degree, exact,
  both textbook special cases, roots at the origin and on the imaginary axis
  (:mod:`tiltcli.controllers.routh_table`, built on
  :mod:`tiltcli.controllers.routh_epsilon` and :mod:`tiltcli.controllers.routh_sturm`);
* :func:`ideal_loop_polynomial`, :func:`closed_form_condition`, :func:`gain_margins`,
  :data:`LOOPS`: the ideal altitude, pitch and speed loops
  (:mod:`tiltcli.controllers.loops`);
* :func:`poles_summary`: damping and time-constant figures of a set of poles
  (:mod:`tiltcli.controllers.poles`).

The sampled closed loop is judged by the Jury test instead
(:mod:`tiltcli.controllers.jury`): Routh-Hurwitz is for polynomials in ``s``.
"""

from __future__ import annotations

from tiltcli.controllers.loops import (
    LOOPS,
    closed_form_condition,
    gain_margins,
    ideal_loop_polynomial,
)
from tiltcli.controllers.poles import poles_summary
from tiltcli.controllers.routh_table import (
    DEFAULT_RTOL,
    RouthError,
    RouthResult,
    format_routh,
    routh_array,
)

__all__ = [
    "DEFAULT_RTOL",
    "LOOPS",
    "RouthError",
    "RouthResult",
    "closed_form_condition",
    "format_routh",
    "gain_margins",
    "ideal_loop_polynomial",
    "poles_summary",
    "routh_array",
]
