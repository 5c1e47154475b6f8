"""Jury test and exact characteristic polynomial (``tiltcli tune-check``'s closed-loop verdict).

Ground truth: roots chosen by construction, ``numpy.roots`` away from the unit circle,
``numpy.poly`` of the eigenvalues of well-conditioned matrices, and textbook examples
(Ogata, *Discrete-Time Control Systems*, 2nd ed., section 4-3; the worked examples of
NPTEL course 108103008, *Digital Control*, module 3, IIT Guwahati).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from _hypothesis import PROPERTY
from _jury_matrices import clustered_matrix, defective_matrix  # next to this file
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tiltcli.controllers import jury as jury_module
from tiltcli.controllers.jury import (
    JuryError,
    JuryResult,
    characteristic_polynomial,
    format_jury,
    jury_test,
)


def assert_consistent(result: JuryResult) -> None:
    assert result.stable == (result.verdict == "stable")
    if result.roots_outside is not None:
        assert result.roots_inside is not None
        assert result.roots_outside + result.roots_inside == result.degree
        assert result.singular_row is None
        assert result.stable == (result.roots_outside == 0)
        assert result.stable == all(ok for _, ok in result.conditions)


# --------------------------------------------------------------------------------------
# property tests
# --------------------------------------------------------------------------------------


@st.composite
def polynomials_from_roots(draw: st.DrawFn) -> tuple[np.ndarray, int]:
    """Real polynomials of degree 1-14 from real roots and conjugate pairs with magnitudes
    in [0.05, 3] at least 1e-3 from the unit circle; returns (coefficients, roots outside)."""
    degree = draw(st.integers(1, 14))
    radii = st.floats(0.05, 3.0).filter(lambda r: abs(r - 1.0) >= 1e-3)
    roots: list[complex] = []
    while len(roots) < degree:
        radius = draw(radii)
        if degree - len(roots) >= 2 and draw(st.booleans()):
            angle = draw(st.floats(0.01, math.pi - 0.01))
            root = radius * complex(math.cos(angle), math.sin(angle))
            roots += [root, root.conjugate()]
        else:
            roots.append(radius * draw(st.sampled_from([-1.0, 1.0])))
    gain = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** draw(st.floats(-3.0, 3.0))
    outside = sum(abs(r) > 1.0 for r in roots)
    return gain * np.real(np.poly(roots)), outside


@PROPERTY
@given(polynomials_from_roots())
def test_roots_outside_match_constructed_roots(case: tuple[np.ndarray, int]) -> None:
    coeffs, outside = case
    result = jury_test(coeffs)
    assert_consistent(result)
    assert result.verdict == ("stable" if outside == 0 else "unstable")
    if result.singular_row is None:
        assert result.roots_outside == outside
    else:  # Jury's singular case (here: roots in pairs z, 1/z, as -0.3 and -1/0.3): the
        # verdict holds, and no count is claimed
        assert outside > 0 and result.roots_outside is None


@PROPERTY
@given(st.lists(st.floats(-5.0, 5.0), min_size=2, max_size=13))
def test_roots_outside_match_numpy_on_random_coefficients(coeffs: list[float]) -> None:
    assume(abs(coeffs[0]) > 1e-3)
    roots = np.roots(coeffs)
    assume(roots.size == len(coeffs) - 1)
    assume(np.min(np.abs(np.abs(roots) - 1.0)) > 1e-6)
    outside = int(np.sum(np.abs(roots) > 1.0))
    result = jury_test(coeffs)
    assert_consistent(result)
    if result.singular_row is None:
        assert result.roots_outside == outside
    else:  # e.g. 0.25 z^2 + z + 0.25, roots z and 1/z: no count, never "stable"
        assert result.verdict != "stable" and outside >= 1


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.integers(0, 2**32 - 1))
def test_characteristic_polynomial_matches_eigenvalues(n: int, seed: int) -> None:
    """Well-conditioned random matrices: exact det(zI - A) against numpy.poly(eig(A))."""
    rng = np.random.default_rng(seed)
    matrix = rng.standard_normal((n, n)) / math.sqrt(n)
    exact = np.array([float(c) for c in characteristic_polynomial(matrix)])
    reference = np.poly(np.linalg.eigvals(matrix))
    assert exact[0] == 1.0
    assert np.allclose(exact, reference.real, rtol=1e-9, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12), st.floats(0.3, 1.7), st.integers(0, 2**32 - 1))
def test_roots_outside_match_eigenvalues_of_random_matrices(
    n: int, radius: float, seed: int
) -> None:
    """Matrix -> exact det(zI - A) -> Jury, against the eigenvalues (away from |z| = 1)."""
    rng = np.random.default_rng(seed)
    matrix = rng.standard_normal((n, n))
    matrix *= radius / np.max(np.abs(np.linalg.eigvals(matrix)))
    magnitudes = np.abs(np.linalg.eigvals(matrix))
    assume(np.min(np.abs(magnitudes - 1.0)) > 1e-6)
    result = jury_test(characteristic_polynomial(matrix))
    assert_consistent(result)
    assert result.roots_outside == int(np.sum(magnitudes > 1.0))


@pytest.mark.parametrize(
    "coeffs",
    [
        [1.0, 2.0, 1.0, 0.5],  # row b starts with b_0 = 0
        [2.0, 1.0, 0.0, 1.0, 0.5],  # a zero inside row b
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.5],  # z^5 + 0.5: rows b .. with zero leading entries
        [1.0, 0.0, 0.0, 0.0, 0.0, 2.0],
        [1.0, 0.0, 0.5, 0.0, 0.25],
    ],
)
def test_zero_leading_entries_that_are_not_singular(coeffs: list[float]) -> None:
    """A zero first entry of a derived row is not a singular case (its delta, the last
    entry, is non-zero): the count still holds (roots more than 0.1 from the circle)."""
    roots = np.roots(coeffs)
    assert np.min(np.abs(np.abs(roots) - 1.0)) > 0.1
    result = jury_test(coeffs)
    assert result.singular_row is None
    assert result.roots_outside == int(np.sum(np.abs(roots) > 1.0))


# --------------------------------------------------------------------------------------
# exact characteristic polynomial
# --------------------------------------------------------------------------------------


def test_characteristic_polynomial_is_exact_on_companion_and_triangular_matrices() -> None:
    coeffs = [Fraction(1), Fraction(-3, 4), Fraction(5, 8), Fraction(-1, 1024), Fraction(3)]
    companion = np.zeros((4, 4))
    companion[0, :] = [-float(c) for c in coeffs[1:]]
    companion[1:, :-1] = np.eye(3)
    assert characteristic_polynomial(companion) == coeffs
    triangular = np.triu(np.full((3, 3), 7.25)) + np.diag([0.5, -2.0, 0.1])
    diagonal = [Fraction(v) for v in np.diag(triangular)]
    expected = [Fraction(1), -sum(diagonal)]
    expected.append(
        diagonal[0] * diagonal[1] + diagonal[0] * diagonal[2] + diagonal[1] * diagonal[2]
    )
    expected.append(-diagonal[0] * diagonal[1] * diagonal[2])
    assert characteristic_polynomial(triangular) == expected
    assert characteristic_polynomial(np.zeros((0, 0))) == [Fraction(1)]


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (np.ones((2, 3)), "square"),
        (np.array([[1.0, np.nan], [0.0, 1.0]]), "finite"),
        (np.eye(2) * 1j, "real"),
    ],
)
def test_characteristic_polynomial_rejects_bad_matrices(matrix: np.ndarray, message: str) -> None:
    with pytest.raises(JuryError, match=message):
        characteristic_polynomial(matrix)


# --------------------------------------------------------------------------------------
# textbook examples
# --------------------------------------------------------------------------------------


def test_textbook_stable_quartic_and_its_table() -> None:
    """P(z) = z^4 - 1.2 z^3 + 0.07 z^2 + 0.3 z - 0.08: stable, with b_3 = -0.9936,
    b_0 = -0.204, c_2 = 0.946, c_0 = 0.315 (NPTEL 108103008, module 3, lecture 1,
    example 2)."""
    result = jury_test([1.0, -1.2, 0.07, 0.3, -0.08])
    assert_consistent(result)
    assert result.verdict == "stable" and result.roots_outside == 0
    assert [label for label, _ in result.conditions] == [
        "|a_n| < a_0",
        "P(1) > 0",
        "(-1)^4 P(-1) > 0",
        "|b_3| > |b_0|",
        "|c_2| > |c_0|",
    ]
    b, c = result.rows[1], result.rows[2]  # rows scaled by a positive constant: ratios
    assert b[0] / b[3] == pytest.approx(-0.204 / -0.9936, rel=1e-3)
    assert b[1] / b[3] == pytest.approx(-0.0756 / -0.9936, rel=1e-3)
    assert c[0] / c[2] == pytest.approx(0.315 / 0.946, rel=2e-3)


def test_textbook_cubic_with_one_root_outside() -> None:
    """P(z) = z^3 - 1.3 z^2 - 0.08 z + 0.24: unstable, one root outside the unit circle
    (NPTEL 108103008, module 3, lecture 1, example 1 and lecture 2, example 1)."""
    result = jury_test([1.0, -1.3, -0.08, 0.24])
    assert_consistent(result)
    assert result.verdict == "unstable" and result.roots_outside == 1
    assert not all(ok for _, ok in result.conditions)


def test_textbook_roots_on_the_unit_circle_are_inconclusive() -> None:
    """P(z) = z^3 + 0.25 z^2 + z + 0.25 = (z^2 + 1)(z + 0.25): the table is singular
    (NPTEL 108103008, module 3, lecture 1, example 5, which then perturbs z -> (1 + eps) z;
    we report the singular row instead of guessing)."""
    result = jury_test([1.0, 0.25, 1.0, 0.25])
    assert result.verdict == "inconclusive" and result.roots_outside is None
    assert result.singular_row == 2 and "singular" in " ".join(result.notes)


def test_root_exactly_at_one_is_inconclusive_but_rounded_coefficients_are_decided() -> None:
    """(z - 1)(z^2 - 0.1 z - 0.2) = z^3 - 1.1 z^2 - 0.1 z + 0.2, roots 1, 0.5, -0.4. In
    exact coefficients the root at z = 1 makes the table singular; as floats 1.1, 0.1 and
    0.2 are not exact, P(1) < 0 exactly and one root is (just) outside."""
    exact = [Fraction(1), Fraction(-11, 10), Fraction(-1, 10), Fraction(2, 10)]
    result = jury_test(exact)
    assert result.verdict == "inconclusive"
    assert any("z = 1" in note for note in result.notes)
    as_floats = jury_test([1.0, -1.1, -0.1, 0.2])
    p_at_one = sum(Fraction(c) for c in (1.0, -1.1, -0.1, 0.2))
    assert p_at_one < 0 and as_floats.roots_outside == 1


def test_singular_table_with_a_proof_of_instability() -> None:
    """(z^2 + 1)(z - 3): singular (roots at +-j), but P(1) < 0 proves a root beyond 1."""
    result = jury_test(np.polymul([1.0, 0.0, 1.0], [1.0, -3.0]))
    assert result.verdict == "unstable" and result.roots_outside is None
    assert result.singular_row is not None
    assert any("P(1) < 0" in note for note in result.notes)


@pytest.mark.parametrize(
    ("coeffs", "verdict", "outside", "inside"),
    [
        ([1.0, 0.0, -4.0], "unstable", 2, 0),  # z^2 - 4
        ([1.0, 0.0, 0.0, 0.0], "stable", 0, 3),  # z^3: roots at the origin
        ([1.0, -2.0, 0.0], "unstable", 1, 1),  # z (z - 2)
        ([-2.0, 1.0], "stable", 0, 1),  # -2z + 1, sign normalised
        ([3.0], "stable", 0, 0),  # a constant
        ([1.0, -1.0], "inconclusive", None, None),  # z - 1
        ([1.0, 1.0], "inconclusive", None, None),  # z + 1
        ([1.0, 0.0, 1.0], "inconclusive", None, None),  # z^2 + 1
    ],
)
def test_small_cases(
    coeffs: list[float], verdict: str, outside: int | None, inside: int | None
) -> None:
    result = jury_test(coeffs)
    assert_consistent(result)
    assert (result.verdict, result.roots_outside, result.roots_inside) == (
        verdict,
        outside,
        inside,
    )


def test_format_jury_shows_rows_conditions_and_verdict() -> None:
    text = format_jury(jury_test([1.0, -1.2, 0.07, 0.3, -0.08]))
    assert "a   | 0.833333" in text and "b   |" in text and "delta_1" in text
    assert "|c_2| > |c_0|: yes" in text
    assert text.endswith("0 root(s) outside the unit circle; stable")
    singular = format_jury(jury_test([1.0, 0.0, 1.0]))
    assert "not determinable; inconclusive" in singular and "note: singular" in singular


@pytest.mark.parametrize(
    ("coeffs", "message"),
    [([], "empty"), ([0.0, 1.0], "leading"), ([1.0, math.inf], "finite"), ([1j, 1], "real")],
)
def test_bad_coefficients_raise(coeffs: list[complex], message: str) -> None:
    with pytest.raises(JuryError, match=message):
        jury_test(coeffs)


# --------------------------------------------------------------------------------------
# clustered eigenvalues at z = 1 - 1e-4 (100 Hz sampling)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("distance", [1e-4, 1e-8, 1e-12])
def test_clustered_eigenvalues_are_decided_on_both_sides_of_the_circle(distance: float) -> None:
    """Both verdicts agree with the construction within 1e-12 of |z| = 1; the similarity
    moves the eigenvalues by ~1e-14 only."""
    for eigenvalue, stable in ((1.0 - distance, True), (1.0 + distance, False)):
        matrix = clustered_matrix(eigenvalue)
        result = jury_test(characteristic_polynomial(matrix))
        assert result.stable is stable
        assert result.roots_outside == (0 if stable else 1)
        assert bool(np.max(np.abs(np.linalg.eigvals(matrix))) < 1.0) is stable


def test_rounding_the_coefficients_to_floats_loses_the_clustered_verdict() -> None:
    """Why the polynomial is kept exact: the same stable matrix with its characteristic
    polynomial rounded to doubles has roots outside the unit circle."""
    exact = characteristic_polynomial(clustered_matrix(1.0 - 1e-4))
    assert jury_test(exact).stable
    rounded = jury_test([float(c) for c in exact])
    assert rounded.verdict == "unstable" and (rounded.roots_outside or 0) >= 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_defective_stable_matrix_jury_right_where_eigenvalues_are_not(seed: int) -> None:
    """The two verdicts are independent and can disagree: for these exactly stored,
    exactly stable matrices LAPACK's eigenvalues put a root outside the unit circle
    (|z| - 1 ~ +1e-2), while the exact Jury test decides correctly."""
    matrix = defective_matrix(seed)
    assert np.max(np.abs(np.linalg.eigvals(matrix))) > 1.0
    coefficients = characteristic_polynomial(matrix)
    z = Fraction(1) - Fraction(1, 2**10)  # the Jordan eigenvalue is an exact root, 6 times
    assert sum(c * z ** (10 - i) for i, c in enumerate(coefficients)) == 0
    result = jury_test(coefficients)
    assert result.stable and result.roots_outside == 0


# --------------------------------------------------------------------------------------
# the certified fixed-precision signs never change a verdict
# --------------------------------------------------------------------------------------


def _everything(result: JuryResult) -> tuple[object, ...]:
    return (
        result.verdict,
        result.roots_outside,
        result.roots_inside,
        result.degree,
        result.zero_roots,
        result.conditions,
        result.deltas,
        [list(row) for row in result.rows],
        result.singular_row,
        result.notes,
    )


def _exact_signs(coefficients: list[int]) -> list[int]:
    deltas = jury_module._schur_cohn(coefficients).deltas
    return [(d > 0) - (d < 0) for d in deltas]


@PROPERTY
@given(
    st.lists(st.integers(-(2**80), 2**80), min_size=2, max_size=12).filter(lambda c: c[0] != 0),
    st.integers(4, 64),
)
def test_certified_signs_are_the_exact_signs_or_none(coefficients: list[int], bits: int) -> None:
    """At low precision (4-64 bits, so that truncation matters), any sign the error bound
    certifies is the exact sign of ``delta_j`` (exact integer Schur-Cohn recursion)."""
    signs = jury_module._certified_signs(coefficients, bits)
    if signs is not None:
        assert signs == _exact_signs(coefficients)


@PROPERTY
@given(st.integers(1, 16), st.integers(0, 2**32 - 1), st.integers(6, 40))
def test_certified_signs_near_the_circle(degree: int, seed: int, bits: int) -> None:
    """The same near the boundary: integer polynomials with a root pair at radius
    ``1 +- 2^-k`` (tiny deltas), at low precision; certified signs are the exact ones."""
    rng = np.random.default_rng(seed)
    radius = Fraction(1) + Fraction(int(rng.choice([-1, 1])), 2 ** int(rng.integers(1, 40)))
    poly = [Fraction(1), -2 * radius * Fraction(int(rng.integers(-9, 10)), 10), radius**2]
    for _ in range(degree):
        root = Fraction(int(rng.integers(-999, 1000)), 1000)
        poly = [
            a - root * b for a, b in zip([*poly, Fraction(0)], [Fraction(0), *poly], strict=True)
        ]
    first = jury_module._integer_row(poly)
    signs = jury_module._certified_signs(first, bits)
    if signs is not None:
        assert signs == _exact_signs(first)


def _shipped_like_polynomials() -> list[list[Fraction]]:
    matrices = [clustered_matrix(1.0 + d) for d in (1e-4, -1e-4, 1e-8, -1e-8, 1e-12, -1e-12)]
    matrices += [defective_matrix(seed) for seed in range(3)]
    return [characteristic_polynomial(m) for m in matrices]


def test_certified_path_equals_the_exact_path_on_clustered_and_defective_loops() -> None:
    """Every field of the result, the certified path against the exact table alone."""
    for coefficients in _shipped_like_polynomials():
        assert _everything(jury_test(coefficients)) == _everything(
            jury_module._jury(coefficients, ())
        )


@PROPERTY
@given(st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=12))
def test_certified_path_equals_the_exact_path_on_random_coefficients(coeffs: list[float]) -> None:
    assume(coeffs[0] != 0.0)
    assert _everything(jury_test(coeffs)) == _everything(jury_module._jury(coeffs, ()))


def test_the_exact_table_decides_where_the_signs_are_not_certain() -> None:
    """Roots on the circle (a zero delta) are never certified: the exact table reports
    them singular; and a 17-state clustered loop at 64 bits falls back to the exact
    table with the same result."""
    first = jury_module._integer_row([Fraction(1), Fraction(0), Fraction(1)])  # z^2 + 1
    assert jury_module._certified_signs(first, 2048) is None
    assert jury_test([1.0, 0.0, 1.0]).verdict == "inconclusive"
    coefficients = characteristic_polynomial(clustered_matrix(1.0 - 1e-8))
    assert jury_module._certified_signs(jury_module._integer_row(coefficients), 64) is None
    low = jury_module._jury(coefficients, (64,))
    assert _everything(low) == _everything(jury_module._jury(coefficients, ()))
    assert low.stable


def test_a_reciprocal_root_pair_is_unstable_without_a_count() -> None:
    """Found by the property test above: roots -0.3 and -1/0.3 make the polynomial
    palindromic, the first Jury row singular. The verdict is still unstable (a root is
    beyond the unit circle), and the test says it has no root count."""
    result = jury_test(np.poly([-0.3, -1.0 / 0.3]))
    assert result.verdict == "unstable" and result.singular_row == 1
    assert result.roots_outside is None
    assert sum(abs(r) > 1.0 for r in np.roots(np.poly([-0.3, -1.0 / 0.3]))) == 1
