"""Routh-Hurwitz core of ``tiltcli tune-check`` (Kirst & Wang, Eq. 10, section 5.10).

Ground truth is the construction of each polynomial (its roots are chosen) and
``numpy.roots``; special cases follow Ogata, *Modern Control Engineering*, 5th ed.,
section 5-6 and Nise, *Control Systems Engineering*, ch. 6.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _hypothesis import PROPERTY
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tiltcli.controllers.routh import (
    DEFAULT_RTOL,
    RouthError,
    RouthResult,
    closed_form_condition,
    format_routh,
    gain_margins,
    ideal_loop_polynomial,
    poles_summary,
    routh_array,
)

# Table 2 of the paper: (mode, loop, kp, ki, kd)
TABLE_2 = [
    ("helicopter", "altitude", 0.07, 0.003, 0.7),
    ("helicopter", "pitch", 0.29, 0.0018, 0.5),
    ("aeroplane", "altitude", 0.31, 0.052, 0.72),
    ("aeroplane", "speed", 1.1, 0.5, 0.7),
    ("aeroplane", "pitch", 0.6, 0.08, 0.6),
]
TABLE_2_IDS = [f"{mode}-{loop}" for mode, loop, *_ in TABLE_2]


def numpy_counts(coeffs: np.ndarray | list[float], axis_tol: float = 1e-6) -> tuple[int, int]:
    """(roots with Re > axis_tol, roots with |Re| <= axis_tol) from numpy.roots."""
    roots = np.roots(np.asarray(coeffs, dtype=float))
    return int(np.sum(roots.real > axis_tol)), int(np.sum(np.abs(roots.real) <= axis_tol))


def assert_consistent(result: RouthResult) -> None:
    """Invariants that hold for every result."""
    assert result.stable == (result.sign_changes == 0 and result.imaginary_axis_roots == 0)
    assert result.marginal == (result.sign_changes == 0 and result.imaginary_axis_roots > 0)
    assert result.array.shape[0] == result.degree - result.zero_roots + 1
    assert np.array_equal(result.first_column, result.array[:, 0])
    assert set(np.unique(result.first_column_signs)) <= {-1, 1}
    assert 0 <= result.sign_changes + result.imaginary_axis_roots <= result.degree


# --------------------------------------------------------------------------------------
# property tests against known roots and numpy.roots
# --------------------------------------------------------------------------------------

magnitudes = st.floats(0.1, 10.0)
signs = st.sampled_from([-1.0, 1.0])


@st.composite
def polynomials_from_roots(draw: st.DrawFn) -> tuple[np.ndarray, list[complex]]:
    """Real polynomials of degree 1-12 from real roots and conjugate pairs, |Re| >= 0.05."""
    degree = draw(st.integers(1, 12))
    roots: list[complex] = []
    while len(roots) < degree:
        magnitude = draw(magnitudes)
        if degree - len(roots) >= 2 and draw(st.booleans()):
            real = draw(signs) * draw(st.floats(0.05, max(magnitude, 0.05)))
            imag = math.sqrt(max(magnitude**2 - real**2, 0.0)) or draw(st.floats(0.01, 10.0))
            roots += [complex(real, imag), complex(real, -imag)]
        else:
            roots.append(complex(draw(signs) * magnitude, 0.0))
    gain = draw(signs) * 10.0 ** draw(st.floats(-3.0, 3.0))
    return gain * np.real(np.poly(roots)), roots


@PROPERTY
@given(polynomials_from_roots())
def test_rhp_count_matches_constructed_roots(case: tuple[np.ndarray, list[complex]]) -> None:
    coeffs, roots = case
    result = routh_array(coeffs)
    assert_consistent(result)
    expected_rhp = sum(1 for root in roots if root.real > 0.0)
    assert result.sign_changes == expected_rhp
    assert result.imaginary_axis_roots == 0
    assert result.stable == (expected_rhp == 0)
    assert not result.marginal
    # the table itself shows the count (no disagreement with the Sturm-chain cross-check)
    assert int(np.count_nonzero(np.diff(result.first_column_signs))) == expected_rhp
    assert not any("inconclusive" in note for note in result.special_cases)
    computed = np.roots(coeffs)
    if np.all(np.abs(computed.real) > 0.025):  # numpy is inaccurate on repeated roots
        assert result.sign_changes == int(np.sum(computed.real > 0.0))


coefficient_values = st.one_of(
    st.floats(-10.0, 10.0, allow_subnormal=False),
    st.integers(-3, 3).map(float),
)


@PROPERTY
@given(
    st.integers(1, 12).flatmap(
        lambda degree: st.lists(coefficient_values, min_size=degree + 1, max_size=degree + 1)
    )
)
def test_rhp_count_matches_numpy_on_random_coefficients(coeffs: list[float]) -> None:
    assume(abs(coeffs[0]) >= 0.1)
    roots = np.roots(coeffs)
    assume(roots.size == len(coeffs) - 1)
    assume(np.all(np.abs(roots.real) >= 1e-3))
    result = routh_array(coeffs)
    assert_consistent(result)
    assert result.sign_changes == int(np.sum(roots.real > 0.0))
    assert result.imaginary_axis_roots == 0
    assert result.stable == bool(np.all(roots.real < 0.0))


@st.composite
def polynomials_with_axis_roots(draw: st.DrawFn) -> tuple[np.ndarray, int, int]:
    """Integer polynomials with jw-axis pairs, roots at 0 and off-axis factors (exact)."""
    factors: list[list[int]] = []
    axis = draw(st.integers(0, 2))  # roots at the origin
    factors += [[1, 0]] * axis
    rhp = 0
    for omega in draw(st.lists(st.integers(1, 4), max_size=2)):
        factors.append([1, 0, omega * omega])
        axis += 2
    for root in draw(st.lists(st.sampled_from([-3, -2, -1, 1, 2, 3]), max_size=3)):
        factors.append([1, -root])
        rhp += root > 0
    for real, imag in draw(
        st.lists(st.tuples(st.sampled_from([-2, -1, 1, 2]), st.integers(1, 2)), max_size=2)
    ):
        factors.append([1, -2 * real, real * real + imag * imag])
        rhp += 2 * (real > 0)
    assume(factors)
    coeffs = np.array([1.0])
    for factor in factors:
        coeffs = np.polymul(coeffs, np.array(factor, dtype=float))
    return draw(signs) * coeffs, rhp, axis


@PROPERTY
@given(polynomials_with_axis_roots())
def test_imaginary_axis_roots_and_rhp_of_exact_polynomials(
    case: tuple[np.ndarray, int, int],
) -> None:
    coeffs, rhp, axis = case
    result = routh_array(coeffs)
    assert_consistent(result)
    assert (result.sign_changes, result.imaginary_axis_roots) == (rhp, axis)
    assert result.marginal == (rhp == 0 and axis > 0)


@PROPERTY
@given(
    st.integers(1, 8).flatmap(
        lambda degree: st.lists(
            st.sampled_from([-2, -1, 0, 0, 1, 2, 3]), min_size=degree + 1, max_size=degree + 1
        )
    )
)
def test_small_integer_polynomials_full_of_special_cases(coeffs: list[int]) -> None:
    """Zero pivots and zero rows galore; numpy ground truth where it is unambiguous."""
    assume(coeffs[0] != 0)
    roots = np.roots(coeffs)
    assume(roots.size == len(coeffs) - 1)
    assume(np.all(np.abs(roots.real) >= 1e-4))  # no (possibly repeated) axis roots
    result = routh_array(coeffs)
    assert_consistent(result)
    assert result.sign_changes == int(np.sum(roots.real > 0.0))
    assert result.imaginary_axis_roots == 0


# --------------------------------------------------------------------------------------
# constructed special cases
# --------------------------------------------------------------------------------------

# (coefficients, RHP roots, imaginary-axis roots, stable, marginal, expected row kinds)
SPECIAL_CASES = [
    ([1, 1, 2, 2, 3], 2, 0, False, False, {"epsilon"}),
    ([1, 2, 2, 4, 11, 10], 2, 0, False, False, {"epsilon"}),
    ([1, 1, 1, 1], 0, 2, False, True, {"auxiliary"}),
    (np.polymul([1, 0, 4], np.polymul([1, 1], [1, 2])), 0, 2, False, True, {"auxiliary"}),
    (np.polymul(np.polymul([1, 0, 1], [1, 0, 4]), [1, 3]), 0, 4, False, True, {"auxiliary"}),
    ([1, 0, 0, 0, -1], 1, 2, False, False, {"auxiliary", "epsilon"}),
    (np.polymul([1, 0], np.polymul([1, 1], [1, 2])), 0, 1, False, True, set()),
    ([1, 2, 1, 2], 0, 2, False, True, {"auxiliary"}),  # (s^2 + 1)(s + 2)
    ([1, 0, 1, 0, 0, 0, -2, 1], 4, 0, False, False, {"epsilon"}),  # two nested epsilons
    ([-1, -3, -2], 0, 0, True, False, set()),  # -(s + 1)(s + 2)
    ([1, 0, -1], 1, 0, False, False, {"auxiliary"}),  # (s - 1)(s + 1): symmetric, real
    ([2.5], 0, 0, True, False, set()),
]
SPECIAL_IDS = [
    "s4+s3+2s2+2s+3",
    "ogata-s5",
    "s3+s2+s+1",
    "(s2+4)(s+1)(s+2)",
    "(s2+1)(s2+4)(s+3)",
    "s4-1",
    "s(s+1)(s+2)",
    "(s2+1)(s+2)",
    "s7+s5-2s+1",
    "negative-leading",
    "s2-1",
    "constant",
]


@pytest.mark.parametrize(
    ("coeffs", "rhp", "axis", "stable", "marginal", "kinds"), SPECIAL_CASES, ids=SPECIAL_IDS
)
def test_constructed_special_cases(
    coeffs: list[float], rhp: int, axis: int, stable: bool, marginal: bool, kinds: set[str]
) -> None:
    result = routh_array(coeffs)
    assert_consistent(result)
    assert (result.sign_changes, result.imaginary_axis_roots) == (rhp, axis)
    assert (result.stable, result.marginal) == (stable, marginal)
    assert set(result.row_kinds) - {""} == kinds
    if len(coeffs) > 1:
        assert numpy_counts(coeffs) == (rhp, axis)
    if kinds:
        assert result.special_cases
    if "epsilon" in kinds:
        assert any("epsilon" in note for note in result.special_cases)
    if "auxiliary" in kinds:
        assert any("auxiliary polynomial" in note for note in result.special_cases)


def test_epsilon_table_shows_the_limit_signs() -> None:
    """s^4 + s^3 + 2s^2 + 2s + 3: s^2 row (0, 3) -> (eps, 3); s^1 = 2 - 3/eps -> -inf."""
    result = routh_array([1, 1, 2, 2, 3])
    assert result.row_kinds == ("", "", "epsilon", "", "")
    assert list(result.first_column_signs) == [1, 1, 1, -1, 1]
    assert list(np.sign(result.first_column)) == [1, 1, 1, -1, 1]
    assert 0.0 < result.array[2, 0] < 1e-4
    assert result.array[2, 1] == 3.0
    assert result.array[3, 0] < -1e4
    assert result.array[4, 0] == pytest.approx(3.0)


def test_zero_row_is_replaced_by_the_auxiliary_derivative() -> None:
    """(s^2 + 1)(s^2 + 4)(s + 3): zero s^3 row, A = 3 s^4 + 15 s^2 + 12, dA/ds = 12 s^3 + 30 s."""
    result = routh_array(np.polymul(np.polymul([1, 0, 1], [1, 0, 4]), [1, 3]))
    assert result.row_kinds[2] == "auxiliary"
    assert result.array[1].tolist() == [3.0, 15.0, 12.0]
    assert result.array[2].tolist() == [12.0, 30.0, 0.0]
    assert any(
        "degree 4" in note and "4 on the imaginary axis" in note for note in result.special_cases
    )


def test_repeated_imaginary_axis_roots_are_flagged() -> None:
    result = routh_array(np.polymul(np.polymul([1, 0, 1], [1, 0, 1]), [1, 1]))
    assert (result.sign_changes, result.imaginary_axis_roots, result.marginal) == (0, 4, True)
    assert any("repeated imaginary-axis" in note for note in result.special_cases)
    double_origin = routh_array([1, 1, 0, 0])
    assert (double_origin.zero_roots, double_origin.imaginary_axis_roots) == (2, 2)
    assert any("repeated root at the origin" in note for note in double_origin.special_cases)


def test_epsilon_before_axis_roots_is_caught_by_the_cross_check() -> None:
    """(s^2 + 1)(s^4 + s^3 + 1): the epsilon table hides +-j; the Sturm chain does not."""
    coeffs = np.polymul([1, 0, 1], [1, 1, 0, 0, 1])
    result = routh_array(coeffs)
    assert (result.sign_changes, result.imaginary_axis_roots) == (2, 2)
    assert numpy_counts(coeffs) == (2, 2)
    assert any("inconclusive" in note for note in result.special_cases)


def test_scaling_the_polynomial_changes_nothing() -> None:
    for coeffs in ([1, 1, 2, 2, 3], [1, 2, 1, 2], [1, 0.7, 0.07, 0.049]):
        reference = routh_array(coeffs)
        for scale in (1e-200, 1e-9, 7.0, -3.0, 1e150):
            scaled = routh_array(np.asarray(coeffs, dtype=float) * scale)
            assert scaled.sign_changes == reference.sign_changes
            assert scaled.imaginary_axis_roots == reference.imaginary_axis_roots


def test_tiny_constant_term_is_a_root_near_not_at_the_origin() -> None:
    result = routh_array([1, 3, 2, 1e-14])
    assert (result.stable, result.zero_roots) == (True, 0)


@pytest.mark.parametrize(
    ("coeffs", "rhp"),
    [
        ([1.0, 3.522607704761433e-43, 0, 0, 0, 0, 0, 0, 0, 1.0, 0, 1.0], 6),
        ([1.0, 0, 0, 0, 0, 0, 0, 1.7000432562691856e-238, 0, 1.0, 1.0], 4),
        (
            [
                -1.0,
                0.0,
                -1.6333814541982474e-279,
                0,
                0,
                0,
                -6.646237926692516e-135,
                3.0,
                0,
                0,
                0,
                -7.335069245103405,
            ],
            6,
        ),
    ],
    ids=["tiny-pivot", "tiny-middle", "nested-epsilons"],
)
def test_tiny_coefficients_next_to_zero_pivots(coeffs: list[float], rhp: int) -> None:
    """Found by hypothesis: a tiny input pivot must not be mixed with rounded zeros."""
    result = routh_array(coeffs)
    assert (result.sign_changes, result.imaginary_axis_roots) == (rhp, 0)
    assert numpy_counts(coeffs) == (rhp, 0)


def test_many_zero_pivots_fall_back_to_numeric_epsilons() -> None:
    coeffs = [1.0] + [0.0] * 29 + [1.0]  # s^30 + 1: roots e^{j pi (2k+1)/30}, two at +-j
    result = routh_array(coeffs)
    assert (result.sign_changes, result.imaginary_axis_roots) == (14, 2)
    assert numpy_counts(coeffs) == (14, 2)
    assert any("budget" in note for note in result.special_cases)


def test_rtol_zero_analyses_the_coefficients_exactly() -> None:
    kp, kd = 0.07, 0.7
    coeffs = [1.0, kd, kp, kd * kp]  # the float product is off the boundary by ~1e-18
    exact = routh_array(coeffs, rtol=0.0)
    assert not exact.marginal and exact.imaginary_axis_roots == 0
    tolerant = routh_array(coeffs)
    assert tolerant.marginal
    assert any("within a relative" in note for note in tolerant.special_cases)
    assert tolerant.row_kinds[2] == "auxiliary"


def test_format_routh_labels_rows_and_marks_special_rows() -> None:
    text = format_routh(routh_array([1, 1, 2, 2, 3]))
    lines = text.splitlines()
    assert [line.split("|")[0].strip() for line in lines[:5]] == ["s^4", "s^3", "s^2", "s^1", "s^0"]
    assert "(eps)" in lines[2]
    assert "RHP roots): 2" in lines[-1] and "unstable" in lines[-1]
    aux_text = format_routh(routh_array([1, 1, 1, 1]))
    assert "(aux')" in aux_text and "marginal" in aux_text
    origin_text = format_routh(routh_array([1, 3, 2, 0]))
    assert origin_text.startswith("(table of P(s) / s^1)")


# --------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("coeffs", "message"),
    [
        ([], "empty"),
        ([0.0, 1.0, 2.0], "leading coefficient"),
        ([1.0, float("nan"), 2.0], "not finite"),
        ([1.0, 2.0, float("inf")], "not finite"),
        ([float("-inf"), 1.0], "not finite"),
        ([[1.0, 2.0], [3.0, 4.0]], "1-D"),
        ([1.0 + 1.0j, 2.0], "real"),
    ],
    ids=["empty", "leading-zero", "nan", "inf", "minus-inf", "2d", "complex"],
)
def test_invalid_coefficients_raise_routh_error(coeffs: list[float], message: str) -> None:
    with pytest.raises(RouthError, match=message) as raised:
        routh_array(coeffs)
    assert isinstance(raised.value, ValueError)
    assert "\n" not in str(raised.value)


def test_invalid_loop_and_gains() -> None:
    with pytest.raises(ValueError, match="unknown loop"):
        ideal_loop_polynomial("yaw", 1.0, 1.0, 1.0)
    with pytest.raises(RouthError, match="not finite"):
        ideal_loop_polynomial("pitch", float("nan"), 1.0, 1.0)
    with pytest.raises(RouthError, match="degenerate"):
        ideal_loop_polynomial("speed", 1.0, 1.0, -1.0)
    assert closed_form_condition("speed", 1.0, 1.0, -1.0)[0] is False
    with pytest.raises(RouthError, match="rtol"):
        routh_array([1.0, 1.0], rtol=-1.0)


# --------------------------------------------------------------------------------------
# the ideal loops of Eq. (10) and the paper's Table 2 gains
# --------------------------------------------------------------------------------------


def test_ideal_loop_polynomials() -> None:
    assert ideal_loop_polynomial("altitude", 0.07, 0.003, 0.7).tolist() == [1.0, 0.7, 0.07, 0.003]
    assert ideal_loop_polynomial("pitch", 0.6, 0.08, 0.6).tolist() == [1.0, 0.6, 0.6, 0.08]
    assert ideal_loop_polynomial("speed", 1.1, 0.5, 0.7).tolist() == [1.7, 1.1, 0.5]


@pytest.mark.parametrize(("mode", "loop", "kp", "ki", "kd"), TABLE_2, ids=TABLE_2_IDS)
def test_table_2_gains_give_stable_ideal_loops(
    mode: str, loop: str, kp: float, ki: float, kd: float
) -> None:
    coeffs = ideal_loop_polynomial(loop, kp, ki, kd)
    result = routh_array(coeffs)
    verdict, condition = closed_form_condition(loop, kp, ki, kd)
    assert result.stable and verdict
    assert np.all(np.roots(coeffs).real < 0.0)
    assert result.special_cases == []
    assert "<" not in condition and "=" in condition


def test_closed_form_condition_text_has_the_numbers() -> None:
    verdict, condition = closed_form_condition("altitude", 0.07, 0.003, 0.7)
    assert verdict
    assert "K_D K_P = 0.049 > K_I = 0.003" in condition
    verdict, condition = closed_form_condition("speed", 1.1, 0.5, 0.7)
    assert verdict and condition == "1 + K_D = 1.7 > 0, K_P = 1.1 > 0, K_I = 0.5 > 0"


def test_integral_gain_above_kd_kp_is_unstable_with_two_rhp_roots() -> None:
    kp, ki, kd = 0.07, 0.06, 0.7  # K_D K_P = 0.049 < K_I
    coeffs = ideal_loop_polynomial("altitude", kp, ki, kd)
    result = routh_array(coeffs)
    verdict, condition = closed_form_condition("altitude", kp, ki, kd)
    assert not verdict and "K_D K_P = 0.049 < K_I = 0.06" in condition
    assert (result.sign_changes, result.stable, result.marginal) == (2, False, False)
    assert numpy_counts(coeffs) == (2, 0)


@pytest.mark.parametrize(
    ("mode", "loop", "kp", "ki", "kd"),
    [row for row in TABLE_2 if row[1] != "speed"],
    ids=[i for i, row in zip(TABLE_2_IDS, TABLE_2, strict=True) if row[1] != "speed"],
)
def test_integral_gain_equal_to_kd_kp_is_marginal(
    mode: str, loop: str, kp: float, ki: float, kd: float
) -> None:
    """At K_I = K_D K_P (computed in floating point) the roots are -K_D and +-j sqrt(K_P)."""
    boundary_ki = kd * kp
    coeffs = ideal_loop_polynomial(loop, kp, boundary_ki, kd)
    result = routh_array(coeffs)
    assert (result.sign_changes, result.imaginary_axis_roots) == (0, 2)
    assert result.marginal and not result.stable
    verdict, condition = closed_form_condition(loop, kp, boundary_ki, kd)
    assert not verdict and f"= K_I = {boundary_ki:.4g}" in condition
    roots = np.roots(coeffs)
    assert np.sum(np.abs(roots.real) < 1e-9) == 2
    assert np.sort(np.abs(roots.imag))[-1] == pytest.approx(math.sqrt(kp))


positive_gains = st.floats(-2.0, 1.0).map(lambda exponent: 10.0**exponent)


@PROPERTY
@given(positive_gains, positive_gains, positive_gains, st.sampled_from(["altitude", "pitch"]))
def test_cubic_closed_form_agrees_with_routh_and_numpy(
    kp: float, ki: float, kd: float, loop: str
) -> None:
    assume(abs(kd * kp - ki) > 1e-6 * (kd * kp + ki))
    coeffs = ideal_loop_polynomial(loop, kp, ki, kd)
    verdict, _ = closed_form_condition(loop, kp, ki, kd)
    result = routh_array(coeffs)
    assert verdict == result.stable == bool(np.all(np.roots(coeffs).real < 0.0))
    assert result.sign_changes == (0 if verdict else 2)


@PROPERTY
@given(st.floats(-0.95, 3.0), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_speed_closed_form_agrees_with_routh_and_numpy(kd: float, kp: float, ki: float) -> None:
    assume(abs(kp) > 1e-3 and abs(ki) > 1e-3)
    coeffs = ideal_loop_polynomial("speed", kp, ki, kd)
    verdict, _ = closed_form_condition("speed", kp, ki, kd)
    result = routh_array(coeffs)
    assert verdict == result.stable == bool(np.all(np.roots(coeffs).real < 0.0))
    assert verdict == (kp > 0.0 and ki > 0.0)


# --------------------------------------------------------------------------------------
# gain margins
# --------------------------------------------------------------------------------------


def scaled_gains(
    kp: float, ki: float, kd: float, name: str, factor: float
) -> tuple[float, float, float]:
    gains = {"kp": kp, "ki": ki, "kd": kd}
    gains[name] *= factor
    return gains["kp"], gains["ki"], gains["kd"]


def numpy_stable(loop: str, kp: float, ki: float, kd: float) -> bool:
    return bool(np.all(np.roots(ideal_loop_polynomial(loop, kp, ki, kd)).real < 0.0))


def check_margins(loop: str, kp: float, ki: float, kd: float) -> None:
    margins = gain_margins(loop, kp, ki, kd)
    assert set(margins) == {"kp", "ki", "kd"}
    for name, bounds in margins.items():
        low, high = bounds["min_factor"], bounds["max_factor"]
        assert low is not None and high is not None
        assert 0.0 <= low < 1.0 < high
        inside_high = high * (1.0 - 1e-6) if math.isfinite(high) else 1e6
        inside_low = low * (1.0 + 1e-6) if low > 0.0 else 1e-6
        for factor in (inside_high, inside_low):
            gains = scaled_gains(kp, ki, kd, name, factor)
            assert numpy_stable(loop, *gains), (name, factor)
            assert routh_array(ideal_loop_polynomial(loop, *gains)).stable
            assert closed_form_condition(loop, *gains)[0]
        for factor, bounded in (
            (high * (1.0 + 1e-6), math.isfinite(high)),
            (low * (1.0 - 1e-6), low > 0.0),
        ):
            if bounded:
                gains = scaled_gains(kp, ki, kd, name, factor)
                assert not numpy_stable(loop, *gains), (name, factor)
                assert routh_array(ideal_loop_polynomial(loop, *gains)).sign_changes == 2
                assert not closed_form_condition(loop, *gains)[0]


@pytest.mark.parametrize(("mode", "loop", "kp", "ki", "kd"), TABLE_2, ids=TABLE_2_IDS)
def test_gain_margins_of_table_2(mode: str, loop: str, kp: float, ki: float, kd: float) -> None:
    check_margins(loop, kp, ki, kd)


def test_gain_margins_closed_forms() -> None:
    kp, ki, kd = 0.07, 0.003, 0.7
    margins = gain_margins("altitude", kp, ki, kd)
    assert margins["ki"] == {"min_factor": 0.0, "max_factor": pytest.approx(kd * kp / ki)}
    assert margins["kp"] == {"min_factor": pytest.approx(ki / (kd * kp)), "max_factor": math.inf}
    assert margins["kd"] == {"min_factor": pytest.approx(ki / (kd * kp)), "max_factor": math.inf}
    speed = gain_margins("speed", 1.1, 0.5, -0.5)
    assert speed["kd"] == {"min_factor": 0.0, "max_factor": pytest.approx(2.0)}
    assert speed["kp"] == {"min_factor": 0.0, "max_factor": math.inf}
    no_fix = gain_margins("pitch", -1.0, 1.0, 1.0)
    assert no_fix["kd"] == no_fix["ki"] == {"min_factor": None, "max_factor": None}
    unstable = gain_margins("pitch", 0.1, 1.0, 1.0)  # K_I ten times too large
    assert unstable["ki"]["max_factor"] == pytest.approx(0.1)


@settings(max_examples=100, deadline=None)
@given(positive_gains, positive_gains, positive_gains)
def test_gain_margins_bracket_stability(kp: float, kd: float, ki_fraction: float) -> None:
    ki = kd * kp * min(ki_fraction, 10.0) / 11.0  # stable: K_I < K_D K_P
    check_margins("altitude", kp, ki, kd)


# --------------------------------------------------------------------------------------
# pole summary
# --------------------------------------------------------------------------------------


def test_poles_summary() -> None:
    summary = poles_summary(np.roots([1.0, 3.0, 2.0]))
    assert summary["min_damping"] == pytest.approx(1.0)
    assert summary["slowest_time_constant_s"] == pytest.approx(1.0)
    assert sorted(summary["poles"]) == [[-2.0, 0.0], [-1.0, 0.0]]
    pair = poles_summary([-1 + 1j, -1 - 1j, -5.0])
    assert pair["min_damping"] == pytest.approx(1.0 / math.sqrt(2.0))
    assert pair["slowest_time_constant_s"] == pytest.approx(1.0)
    origin = poles_summary([0.0, -1.0])
    assert origin["min_damping"] == 0.0 and origin["slowest_time_constant_s"] == math.inf
    unstable = poles_summary([0.5 + 1j, 0.5 - 1j])
    assert unstable["min_damping"] < 0.0 and unstable["slowest_time_constant_s"] == math.inf
    assert poles_summary([]) == {
        "min_damping": math.inf,
        "slowest_time_constant_s": 0.0,
        "poles": [],
    }
    with pytest.raises(ValueError, match="finite"):
        poles_summary([complex("nan")])


def test_poles_summary_of_the_helicopter_altitude_loop() -> None:
    summary = poles_summary(np.roots(ideal_loop_polynomial("altitude", 0.07, 0.003, 0.7)))
    assert 0.0 < summary["min_damping"] <= 1.0
    assert 1.0 < summary["slowest_time_constant_s"] < 100.0
    assert len(summary["poles"]) == 3


def test_default_tolerance_is_a_few_ulps() -> None:
    assert 0.0 < DEFAULT_RTOL < 1e-13
