"""Jury stability test of a sampled closed loop, on the characteristic polynomial of its matrix.

``tiltcli tune-check`` decides whether the sampled closed loop ``x[k+1] = Phi x[k]`` of
the paper's controller (Kirst & Wang, section 5.10; linearised about trim by
:mod:`tiltcli.sim.linearise`) is stable in two independent ways: the spectral radius of
``Phi`` (LAPACK eigenvalues) and, here, the Jury test of ``det(zI - Phi)`` computed from
the *entries* of ``Phi``, never from its eigenvalues.

This module provides

* :func:`characteristic_polynomial`: the coefficients of ``det(zI - A)`` of a float
  matrix, exactly (:class:`fractions.Fraction`);
* :func:`jury_test`: the Jury stability table (Ogata, *Discrete-Time Control Systems*,
  2nd ed., section 4-3; Jury, *Theory and Application of the z-Transform Method*, 1964),
  with the number of roots outside the unit circle from the same table (Schur-Cohn
  recursion, Marden, *Geometry of Polynomials*, 2nd ed., 1966, section 42);
* :func:`format_jury`: the table as text.

Algorithm notes
---------------
*Why exact arithmetic.* At 100 Hz sampling the slow modes of the closed loop sit within
``1e-4 .. 1e-3`` of ``z = 1`` (shipped config: 6 to 8 of 11 to 17 eigenvalues within
``1e-2``, the closest at ``1 - 6.3e-5``). The coefficients of a polynomial with such a
cluster are large (of the order of the binomial coefficients, ``C(17, 8) = 24310``) and
cancel massively at ``z = 1``: rounding them to double precision moves the clustered
roots by far more than their distance to the unit circle. (When this was written, the
exact Jury test of the *rounded* coefficients found 3 to 6 roots outside the circle for
each of the four shipped design points, all stable.) A floating-point characteristic
polynomial (Faddeev-LeVerrier, Hessenberg recurrence in floats, ``numpy.poly``) and a
floating-point Jury table would each decide on a different polynomial. Both steps are
therefore exact:

1. Every float is a binary rational, so ``Phi = M / 2^k`` with an integer matrix ``M``
   (``k`` the largest number of binary places of an entry). The characteristic
   polynomial of ``M`` is computed with the division-free Samuelson-Berkowitz algorithm
   in Python integers (Berkowitz, *Inf. Process. Lett.* 18, 1984): ``O(n^4)`` integer
   operations, no rounding, no pivoting. The coefficients of ``det(zI - Phi)`` are then
   ``c_j(M) / 2^(k j)``, exact. (An orthogonal Hessenberg reduction first would be
   backward stable, but it would change the matrix by ``eps ||Phi||``; the exact route
   decides on the matrix exactly as stored.)
2. The Jury table is run in integers: the coefficients are multiplied by a common
   positive denominator, and every derived row is divided exactly by the ``|delta|`` two
   rows up (a fraction-free, Bareiss-like step). Positive row scaling changes none of
   the conditions (they compare magnitudes within a row, and signs), and the exact
   division keeps the integers growing linearly, not doubling, from row to row.

The verdict is therefore the exact verdict for the stored matrix: the only errors are
those already in ``Phi`` (finite differences in the linearisation), which are common to
both verdicts. Measured: a 17-state matrix with eight eigenvalues clustered at
``1 - 1e-4 .. 1 - 1.7e-4``, lightly damped pairs and one eigenvalue at ``1 - d`` or
``1 + d`` is decided correctly for every ``d`` tried down to ``1e-12`` in the tests
(``tests/test_jury.py``) and down to ``|z| - 1 = +-3e-15`` against 80-digit eigenvalues
of the stored matrix; below ``~1e-14`` the stored matrix's own rounding, not the test,
decides which side of the circle it is on. For a defective eigenvalue (a Jordan block
of size 6 at ``1 - 2^-10``, stored exactly) LAPACK puts it outside the circle by
``~1e-2`` while the exact Jury test is right.

*Certified fast path.* Only the signs of the ``delta_j`` decide (the verdict, the counts
and every textbook condition below are functions of them), and the exact integers grow
to ~30 000 bits for a 17-state loop (7-54 ms a table in CPython's quadratic long
division). :func:`jury_test` therefore runs the same recursion first with every row
truncated to ``p`` bits (``p`` = 512, then 2048) and a rigorous bound on the truncation
error carried along (:func:`_certified_signs`): a ``delta_j`` whose magnitude exceeds its
bound has the sign of the exact one. Only when every sign is certified is that path
used; otherwise (a ``delta`` near or at zero: roots near the circle or in pairs
``z, 1/z``) the exact recursion decides, as before. The verdict is the exact verdict
either way, never changed by the shortcut (``tests/test_jury.py`` compares both paths on
the clustered, defective and random cases); the scaled rows for display are computed
exactly when first asked for. Measured on the shipped loops: 0.1-0.3 ms instead of
7-54 ms a table, 512 bits certified all ten.

*Jury table (Ogata, section 4-3).* For ``P(z) = a_0 z^n + a_1 z^(n-1) + ... + a_n`` with
``a_0 > 0`` the rows are ``a_n ... a_0`` and its reverse, then
``b_k = det[[a_n, a_(n-1-k)], [a_0, a_(k+1)]]``, ``c_k = det[[b_(n-1), b_(n-2-k)],
[b_0, b_(k+1)]]`` and so on; all roots are strictly inside the unit circle if and only if

    |a_n| < a_0,  P(1) > 0,  (-1)^n P(-1) > 0,
    |b_(n-1)| > |b_0|,  |c_(n-2)| > |c_0|,  ...,  |q_2| > |q_0|.

*Counting roots.* Row ``b`` is, highest power first, Marden's
``f_1 = a_n f_0 - a_0 f_0^*`` (``f^*`` the reversed polynomial), and every later row the
same step applied again, down to a constant. With ``delta_j`` the constant term of
``f_j`` (``delta_1 = a_n^2 - a_0^2``, ``delta_2 = b_(n-1)^2 - b_0^2``, ...) and
``P_k = delta_1 ... delta_k``: if no ``delta_j`` is zero, ``P`` has no root on the unit
circle and as many roots inside it as there are negative ``P_k`` (Marden, section 42;
Jury 1964). The textbook conditions are ``delta_1 < 0`` and ``delta_j > 0``
otherwise, i.e. all ``P_k`` negative.

*Singular cases.* ``delta_j = 0``: the leading entry of a derived row as Ogata prints
it (``b_(n-1)``, ``c_(n-2)``, ...) is zero, i.e. the condition on the row above holds
with equality (``|a_n| = a_0``, ``|b_(n-1)| = |b_0|``, ...). It happens when roots lie on
the unit circle or in pairs ``z, 1/z``, and occasionally by accident. The test then
reports ``"inconclusive"`` and says where, except when ``|a_n| > a_0`` (the product of
the root magnitudes exceeds 1), ``P(1) < 0`` or ``(-1)^n P(-1) < 0`` (a real root
beyond ``+1`` or ``-1``) prove a root outside: ``"unstable"``, count unknown. No
perturbation (``z -> (1 + eps) z``) is guessed. A zero *first* entry of a row is not
singular (its ``delta`` is its last entry). Roots at ``z = 0`` (trailing zero
coefficients) are factored out first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from operator import mul
from typing import Literal

import numpy as np
import numpy.typing as npt

from tiltcli.controllers.exact import ZERO

__all__ = [
    "JuryError",
    "JuryResult",
    "characteristic_polynomial",
    "format_jury",
    "jury_test",
]

Verdict = Literal["stable", "unstable", "inconclusive"]


class JuryError(ValueError):
    """Invalid input to the Jury routines (empty, non-finite, zero leading coefficient)."""


@dataclass(frozen=True, eq=False)
class JuryResult:
    """Outcome of :func:`jury_test`.

    Attributes
    ----------
    verdict : {"stable", "unstable", "inconclusive"}
        ``"stable"``: every root strictly inside the unit circle. ``"unstable"``: at least
        one root strictly outside it. ``"inconclusive"``: the table is singular (roots on
        the unit circle or in reciprocal pairs cannot be told apart) and no sign test
        proves a root outside.
    roots_outside : int or None
        Roots with ``|z| > 1`` (with multiplicity), ``None`` when the table is singular.
    roots_inside : int or None
        Roots with ``|z| < 1``, roots at the origin included; ``None`` when singular.
    degree : int
        Degree of the polynomial.
    zero_roots : int
        Roots at ``z = 0`` factored out before the table.
    conditions : list of (str, bool)
        The textbook conditions (Ogata, section 4-3) with their outcome, in order; a
        condition that could not be evaluated (below a singular row) is left out.
    singular_row : int or None
        Index ``j`` of the first ``delta_j = 0`` (1-based), ``None`` if none.
    notes : list of str
        Sign normalisation, factored roots at the origin, singular rows.
    deltas : list of float
        (Property.) ``delta_1 ... delta_m`` of the Schur-Cohn recursion, each row scaled
        to a largest magnitude of 1 (for display; the signs are exact).
    rows : list of numpy.ndarray
        (Property.) The reduced polynomials ``f_0, f_1, ...`` highest power first
        (Ogata's rows ``a``, ``b``, ``c``, ... as printed in his table, each scaled to a
        largest magnitude of 1). Both are computed from the exact table on first access.
    """

    verdict: Verdict
    roots_outside: int | None
    roots_inside: int | None
    degree: int
    zero_roots: int = 0
    conditions: list[tuple[str, bool]] = field(default_factory=list)
    singular_row: int | None = None
    notes: list[str] = field(default_factory=list)
    table: _Table | None = field(default=None, repr=False)

    @property
    def stable(self) -> bool:
        """``verdict == "stable"``."""
        return self.verdict == "stable"

    @property
    def rows(self) -> list[npt.NDArray[np.float64]]:
        """The scaled rows ``f_0, f_1, ...`` (exact table, computed on first access)."""
        if self.table is None:
            return []
        return [np.array(_scaled(row)) for row in self.table.recursion().rows]

    @property
    def deltas(self) -> list[float]:
        """``delta_1 ... delta_m``, each row scaled to a largest magnitude of 1."""
        if self.table is None:
            return []
        return [_scaled(row)[-1] for row in self.table.recursion().rows[1:]]


# --------------------------------------------------------------------------------------
# characteristic polynomial, exact
# --------------------------------------------------------------------------------------


def _binary_places(value: float) -> int:
    """Smallest ``k >= 0`` with ``value * 2^k`` an integer (``value`` finite)."""
    denominator = value.as_integer_ratio()[1]  # a power of two, in lowest terms
    return denominator.bit_length() - 1


def _scaled_integer(value: float, scale: int) -> int:
    """``value * scale`` exactly, for a power of two ``scale`` at least the denominator
    of ``value``."""
    numerator, denominator = value.as_integer_ratio()
    return numerator * (scale // denominator)


def _berkowitz(matrix: list[list[int]]) -> list[int]:
    """Coefficients of ``det(xI - M)`` of an integer matrix, highest power first.

    Samuelson-Berkowitz: with ``M_k`` the leading ``k x k`` block, ``c``, ``r`` and ``a``
    the column, row and diagonal entry added to it, and ``p_k`` the characteristic
    polynomial of ``M_k``,
    ``p_(k+1)(x) = (x - a) p_k(x) - sum_i x^(k-1-i) sum_(l<=i) p_k,l (r M_k^(i-l) c)``
    (from ``adj(xI - M_k) = sum_i x^(k-1-i) sum_(l<=i) p_k,l M_k^(i-l)``). Division-free.
    """
    poly = [1]
    for k in range(len(matrix)):
        block = [r[:k] for r in matrix[:k]]  # M_k, rows
        vector = [matrix[i][k] for i in range(k)]  # c
        row = matrix[k][:k]
        moments: list[int] = []  # r M_k^j c, j = 0 .. k-1
        for _ in range(k):
            moments.append(sum(map(mul, row, vector)))
            vector = [sum(map(mul, r, vector)) for r in block]
        diagonal = matrix[k][k]
        grown = [*poly, 0]
        for j, coefficient in enumerate(poly):
            grown[j + 1] -= diagonal * coefficient
        for i in range(k):  # sum over m <= i of p_k,m (r M_k^(i-m) c)
            grown[i + 2] -= sum(map(mul, poly[: i + 1], reversed(moments[: i + 1])))
        poly = grown
    return poly


def characteristic_polynomial(matrix: npt.ArrayLike) -> list[Fraction]:
    """Exact coefficients of ``det(zI - A)`` of a real float matrix, highest power first.

    Parameters
    ----------
    matrix : array_like, shape (n, n)
        Real, finite entries (e.g. the one-sample transition matrix ``Phi`` of the sampled
        closed loop, paper section 5.10).

    Returns
    -------
    list of fractions.Fraction
        ``[1, c_1, ..., c_n]``, exactly the characteristic polynomial of the matrix as
        stored (its entries are binary rationals; module notes).

    Raises
    ------
    JuryError
        If the matrix is not square, not real or not finite.
    """
    values = np.asarray(matrix)
    if values.ndim != 2 or values.shape[0] != values.shape[1]:
        raise JuryError(f"matrix must be square, got shape {values.shape}")
    floats = _real_finite(values, "matrix entries")
    n = floats.shape[0]
    places = max((_binary_places(float(v)) for v in floats.ravel()), default=0)
    scale = 1 << places
    integers = [[_scaled_integer(float(v), scale) for v in row] for row in floats]
    coefficients = _berkowitz(integers)
    return [Fraction(c, scale**j) for j, c in zip(range(n + 1), coefficients, strict=True)]


# --------------------------------------------------------------------------------------
# Jury table
# --------------------------------------------------------------------------------------


def _real_finite(values: np.ndarray, what: str) -> np.ndarray:
    """``values`` as floats, refused unless real and finite (``what`` names them)."""
    if np.iscomplexobj(values):
        raise JuryError(f"{what} must be real, got complex values")
    floats = values.astype(float)
    if not np.all(np.isfinite(floats)):
        raise JuryError(f"{what} must be finite")
    return floats


def _validated(coeffs: Sequence[float | Fraction] | npt.ArrayLike) -> list[Fraction]:
    if isinstance(coeffs, (list, tuple)) and all(isinstance(c, Fraction) for c in coeffs):
        values = list(coeffs)
    else:
        raw = np.asarray(coeffs)
        if raw.ndim != 1 or raw.size == 0:
            raise JuryError(f"coefficients must be a non-empty 1-D sequence, got shape {raw.shape}")
        floats = _real_finite(raw, "coefficients")
        values = [Fraction(float(v)) for v in floats]
    if not values:
        raise JuryError("coefficients are empty")
    if values[0] == 0:
        raise JuryError(
            "leading coefficient is exactly zero: pass coefficients without leading zeros"
        )
    return values


def _scaled(row: list[int]) -> list[float]:
    """``row`` divided by its largest magnitude (a positive constant), for display:
    Python's integer true division, correctly rounded (the same float as
    ``float(Fraction(v, top))``, without reducing the fraction)."""
    top = max(abs(v) for v in row)
    return [float(v) for v in row] if top == 0 else [v / top for v in row]


def _evaluate(values: list[Fraction], point: int) -> Fraction:
    total = ZERO
    for v in values:
        total = total * point + v
    return total


def _next_row(row: list[int], divisor: int) -> list[int]:
    """One Jury step, highest power first: Ogata's ``b_k = a_n a_(k+1) - a_0 a_(n-1-k)``.

    This is Marden's ``f_(j+1) = f_j(0) f_j - lead(f_j) f_j^*``; its constant term is
    ``delta = f_j(0)^2 - lead(f_j)^2``. The row is divided by ``|divisor| > 0`` (the
    ``delta`` two steps up) when that division is exact, as it is for these determinants
    (Sylvester's identity, as in Bareiss' elimination): positive scaling changes no
    condition and no sign, and it keeps the integers from doubling in length every row.
    """
    lead, const = row[0], row[-1]
    m = len(row) - 1
    following = [const * row[i + 1] - lead * row[m - 1 - i] for i in range(m)]
    scale = abs(divisor)
    if scale <= 1:
        return following
    divided = []
    for v in following:  # one long division per entry (divmod), given up at a remainder
        quotient, remainder = divmod(v, scale)
        if remainder:
            return following
        divided.append(quotient)
    return divided


_ROW_LETTERS = "abcdefghijklmnopqrstuvwxy"


def _row_letter(j: int) -> str:
    """Ogata's name of row ``f_j``: ``a`` (the coefficients), ``b``, ``c``, ..."""
    return _ROW_LETTERS[j] if j < len(_ROW_LETTERS) else f"r{j}"


def _row_condition(j: int, n: int) -> str:
    """Ogata's label of the condition on the ``j``-th derived row (``j = 1``: row ``b``)."""
    letter = _row_letter(j)
    return f"|{letter}_{n - j}| > |{letter}_0|"


@dataclass
class _Recursion:
    rows: list[list[int]]
    deltas: list[int]
    singular_row: int | None


def _integer_row(values: list[Fraction]) -> list[int]:
    """The coefficients times the least common multiple of their denominators (a positive
    constant: it changes no condition and no sign)."""
    common = math.lcm(*(v.denominator for v in values))
    return [v.numerator * (common // v.denominator) for v in values]


def _schur_cohn(first: list[int]) -> _Recursion:
    """Rows ``f_0 .. f_n`` and ``delta_1 .. delta_n``, stopping at the first zero delta.

    Exact in integers (``first``: the coefficients as integers, :func:`_integer_row`).
    """
    rows = [first]
    deltas: list[int] = []
    for j in range(1, len(first)):
        divisor = deltas[-2] if len(deltas) >= 2 else 1
        following = _next_row(rows[-1], divisor)
        rows.append(following)
        deltas.append(following[-1])
        if following[-1] == 0:
            return _Recursion(rows, deltas, j)
    return _Recursion(rows, deltas, None)


class _Table:
    """The integer coefficients of a table and, once asked for, its exact recursion."""

    def __init__(self, first: list[int], recursion: _Recursion | None = None) -> None:
        self.first = first
        self._recursion = recursion

    def recursion(self) -> _Recursion:
        if self._recursion is None:
            self._recursion = _schur_cohn(self.first)
        return self._recursion


#: bits kept per row by :func:`_certified_signs`, tried in turn before the exact table
CERTIFIED_PRECISIONS = (512, 2048)


def _truncated(row: list[int], bits: int) -> tuple[list[int], int]:
    """``row // 2^s`` (floor) with the largest magnitude kept to ``bits`` bits, and ``s``."""
    shift = max(0, max(abs(v) for v in row).bit_length() - bits)
    return [v >> shift for v in row], shift


def _certified_signs(first: list[int], bits: int) -> list[int] | None:
    """Signs (+1/-1) of ``delta_1 .. delta_n`` from the recursion in ``bits``-bit precision,
    or None when any of them is not certain.

    Each computed row ``r`` approximates, entry by entry within ``err``, a positive
    multiple of the exact row ``f_j`` (it differs from :func:`_schur_cohn`'s row by
    positive factors only: that one's exact divisions, the shifts here): the exact
    entries are ``r_i + eps_i`` with ``|eps_i| <= err``. One step
    ``f_i = c r_(i+1) - l r_(m-1-i)`` (``c``, ``l`` the last and first entries) then errs
    by at most
    ``err (|c| + |l| + |r_(i+1)| + |r_(m-1-i)|) + 2 err^2 <= 4 A err + 2 err^2`` with
    ``A = max |r_i|``; a floor division by ``2^s`` divides that bound by ``2^s`` and adds
    less than 1 (rounded up: ``(E >> s) + 2``). A computed ``delta`` with ``|delta| > E``
    has the exact one's sign (positive scaling keeps every sign: ``f_(j+1)`` of ``a f_j``
    is ``a^2 f_(j+1)``). Integers only, no floating point.
    """
    row, shift = _truncated(first, bits)
    err = 1 if shift else 0
    signs = []
    for _ in range(len(first) - 1):
        lead, const = row[0], row[-1]
        m = len(row) - 1
        following = [const * row[i + 1] - lead * row[m - 1 - i] for i in range(m)]
        largest = max(abs(v) for v in row)
        bound = 4 * largest * err + 2 * err * err
        delta = following[-1]
        if abs(delta) <= bound:
            return None
        signs.append(1 if delta > 0 else -1)
        row, shift = _truncated(following, bits)
        err = (bound >> shift) + 2 if shift else bound
    return signs


def _textbook_conditions(first: list[int], deltas: Sequence[int]) -> list[tuple[str, bool]]:
    """Ogata's conditions (section 4-3) that the table (up to a singular row) decides,
    from the integer coefficients ``first`` (a positive multiple of ``P``) and the signs of
    ``delta_1 ..`` (up to the singular one)."""
    n = len(first) - 1
    if n == 0:
        return []  # a non-zero constant: no roots, nothing to check
    at_one = sum(first)
    at_minus_one = sum(v if (n - i) % 2 == 0 else -v for i, v in enumerate(first))
    sign_minus_one = 1 if n % 2 == 0 else -1
    conditions = [
        ("|a_n| < a_0", abs(first[-1]) < first[0]),
        ("P(1) > 0", at_one > 0),
        (f"(-1)^{n} P(-1) > 0", sign_minus_one * at_minus_one > 0),
    ]
    # |const(f_j)| > |lead(f_j)|  <=>  delta_(j+1) = const^2 - lead^2 > 0, rows b .. q
    for j in range(1, n - 1):
        if j >= len(deltas):
            break  # below the singular row
        conditions.append((_row_condition(j, n), deltas[j] > 0))
    return conditions


def jury_test(coeffs: Sequence[float | Fraction] | npt.ArrayLike) -> JuryResult:
    """Jury stability test of a real polynomial in ``z``, in exact arithmetic.

    Parameters
    ----------
    coeffs : sequence of float or fractions.Fraction
        ``[a_0, a_1, ..., a_n]`` for ``P(z) = a_0 z^n + ... + a_n``, highest power first
        (e.g. :func:`characteristic_polynomial` of the closed loop's ``Phi``). Floats are
        taken exactly as the binary rationals they are.

    Returns
    -------
    JuryResult
        Verdict, number of roots outside the unit circle, the textbook conditions.

    Raises
    ------
    JuryError
        Empty, not 1-D, complex or non-finite coefficients, or ``a_0 = 0``.

    Notes
    -----
    Ogata, *Discrete-Time Control Systems*, 2nd ed., section 4-3 (Jury stability test);
    counts from the same table by Marden's theorem (module notes). Kirst & Wang check
    their loops for stability before flying them (section 5.10); this is the test for the
    sampled closed loop. The signs are certified in fixed precision where they can be,
    exact otherwise (module notes: the verdict is the exact one either way).

    Examples
    --------
    >>> jury_test([1.0, -1.2, 0.07, 0.3, -0.08]).verdict  # NPTEL 108103008, module 3, ex. 2
    'stable'
    >>> jury_test([1.0, 0.0, -4.0]).roots_outside  # z^2 - 4
    2
    """
    return _jury(coeffs, CERTIFIED_PRECISIONS)


def _jury(
    coeffs: Sequence[float | Fraction] | npt.ArrayLike, precisions: Sequence[int]
) -> JuryResult:
    """:func:`jury_test`, trying the certified signs at ``precisions`` (none: exact)."""
    values = _validated(coeffs)
    notes: list[str] = []
    if values[0] < 0:
        values = [-v for v in values]
        notes.append("leading coefficient negative: polynomial multiplied by -1")
    degree = len(values) - 1
    zero_roots = 0
    while len(values) > 1 and values[-1] == 0:
        values.pop()
        zero_roots += 1
    if zero_roots:
        notes.append(f"factored out z^{zero_roots}: {zero_roots} root(s) at z = 0 (inside)")
    first = _integer_row(values)
    signs = next(
        (s for s in (_certified_signs(first, bits) for bits in precisions) if s is not None),
        None,
    )
    if signs is not None:
        table = _Table(first)
        recursion = _Recursion([], signs, None)
    else:
        recursion = _schur_cohn(first)
        table = _Table(first, recursion)
    conditions = _textbook_conditions(first, recursion.deltas)
    verdict, outside, inside = _decide(values, recursion, conditions, notes)
    return JuryResult(
        verdict=verdict,
        roots_outside=outside,
        roots_inside=None if inside is None else inside + zero_roots,
        degree=degree,
        zero_roots=zero_roots,
        conditions=conditions,
        singular_row=recursion.singular_row,
        notes=notes,
        table=table,
    )


def _decide(
    values: list[Fraction],
    recursion: _Recursion,
    conditions: list[tuple[str, bool]],
    notes: list[str],
) -> tuple[Verdict, int | None, int | None]:
    """Verdict and ``(outside, inside)`` counts of the reduced polynomial ``values``."""
    n = len(values) - 1
    if recursion.singular_row is None:
        product_sign, inside = 1, 0
        for delta in recursion.deltas:
            product_sign *= 1 if delta > 0 else -1
            inside += product_sign < 0
        outside = n - inside
        if all(ok for _, ok in conditions) != (outside == 0):  # a theorem: only a bug
            notes.append("textbook conditions and Schur-Cohn count disagree (bug): inconclusive")
            return "inconclusive", None, None
        return ("stable" if outside == 0 else "unstable"), outside, inside
    j = recursion.singular_row
    notes.append(
        f"singular Jury table: delta_{j} = 0 (row {_row_letter(j - 1)} has first and last "
        f"entries of equal magnitude, so row {_row_letter(j)} ends in 0): roots on the unit "
        "circle or in pairs z, 1/z, or an accidental zero; no root count"
    )
    at_one, at_minus_one = _evaluate(values, 1), _evaluate(values, -1) * (-1) ** n
    proofs = []
    if abs(values[-1]) > values[0]:
        proofs.append("|a_n| > a_0: the product of the root magnitudes exceeds 1")
    if at_one < 0:
        proofs.append("P(1) < 0: a real root beyond z = 1")
    if at_minus_one < 0:
        proofs.append(f"(-1)^{n} P(-1) < 0: a real root beyond z = -1")
    if proofs:
        notes.append("unstable all the same: " + "; ".join(proofs))
        return "unstable", None, None
    if at_one == 0 or at_minus_one == 0:
        notes.append("a root exactly at z = 1 or z = -1 (on the unit circle)")
    return "inconclusive", None, None


def format_jury(result: JuryResult) -> str:
    """Render a :func:`jury_test` outcome as text: one line per row ``a``, ``b``, ...
    (Marden's ``f_j``, highest power first, scaled, ``%.6g``) with its ``delta_j``, one
    line per textbook condition (Ogata, section 4-3), then the verdict."""
    lines = []
    if result.zero_roots:
        lines.append(f"(table of P(z) / z^{result.zero_roots})")
    for j, row in enumerate(result.rows):
        cells = "  ".join(f"{v:.6g}" for v in row)
        delta = f"   delta_{j} = {result.deltas[j - 1]:.6g}" if j else ""
        lines.append(f"{_row_letter(j).ljust(3)} | {cells}{delta}")
    for label, ok in result.conditions:
        lines.append(f"{label}: {'yes' if ok else 'NO'}")
    count = (
        f"{result.roots_outside} root(s) outside the unit circle"
        if result.roots_outside is not None
        else "roots outside the unit circle: not determinable"
    )
    lines.append(f"{count}; {result.verdict}")
    lines += [f"note: {note}" for note in result.notes]
    return "\n".join(lines)
