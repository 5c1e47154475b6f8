"""Validation of campaign and sweep requests: what the CLI refuses, the library refuses.

A request is checked when it is built (frozen dataclasses, ``__post_init__``) and raises
:class:`ValueError` with one line, the very line ``tiltcli gust`` / ``tiltcli sweep``
print after ``error:`` (option names as the CLI spells them, so a user of either
recognises the rule). Checks that need the scenario (onset times within the run) or the
campaign (a grid's run count) are separate methods, called once those are known.

Entry points
------------
:func:`validate_campaign`
    For :func:`tiltcli.sim.campaign.make_spec`: a disturbance and the campaign options.
:class:`GustRequest`
    Everything ``tiltcli gust`` asks, before the config is loaded.
:class:`SweepRequest` / :func:`validate_sweep`
    The tilt-rate sweep (``--min``, ``--max``, ``--runs``).
:func:`check_fault_map`
    The work of ``tiltcli fault --map`` (its cases, with turbulence times ``--runs``).
:func:`parse_numbers`
    A comma-separated list option (``"2,4,6"``) as finite floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

GRADIENT_RANGE_M = (9.0, 107.0)
"""1-cosine gradient distance H allowed by CS-25.341(a) [m]."""
AMPLITUDE_MAX_M_S = 100.0
"""Largest gust amplitude accepted [m/s, TAS]."""
W20_MAX_M_S = 60.0
W20_MIN_M_S = 0.5  # about 1 kt: below it a Dryden campaign flies every run alike
"""Largest Dryden wind speed at 20 ft [m/s]."""
RUNS_MAX = 1_000_000
SEVERITIES = ("light", "moderate", "severe")
FAULT_MAP_RUNS_MAX = 100_000
"""Most runs one ``tiltcli fault --map`` flies: its calm cases (2 per unit and failure
time, and the reference) plus, with ``--turbulence``, ``--runs`` replicates of 3 per
cell and the reference (about 10 ms a run on 2 cores here: 100000 runs take ~17 min)."""
SWEEP_COUNT_MAX = 10_000
SEED_MAX = 2**63 - 1
WORKERS_MAX = 1024


def _short(value: object, limit: int = 40) -> str:
    """A value as text, cut (a 400-digit integer is not echoed whole)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:20]}... ({len(text)} digits)"


def _finite(value: float) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _gradient_ok(h: float) -> bool:
    return _finite(h) and GRADIENT_RANGE_M[0] <= h <= GRADIENT_RANGE_M[1]


def _amplitude_ok(a: float) -> bool:
    return _finite(a) and abs(a) <= AMPLITUDE_MAX_M_S


def parse_numbers(text: str | None, name: str) -> tuple[float, ...]:
    """``"2, 4,6"`` -> ``(2.0, 4.0, 6.0)``; None -> ``()``.

    Raises
    ------
    ValueError
        ``<name>: expected comma-separated numbers (got '...')`` for text that is not
        numbers, ``<name>: expected finite comma-separated numbers`` for none, NaN or inf.
    """
    if text is None:
        return ()
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{name}: expected comma-separated numbers (got {text!r})") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: expected finite comma-separated numbers (got {text!r})")
    return values


@dataclass(frozen=True)
class GustRequest:
    """A gust, turbulence or grid campaign as asked (option names in the messages).

    Attributes
    ----------
    runs : Monte Carlo runs (Dryden seeds), 1-1000000
    seed : campaign seed, >= 0
    amplitude_m_s : 1-cosine amplitude, finite, within +-100 m/s
    gradient_m : 1-cosine gradient distance, 9-107 m (CS-25.341)
    onset_s : time the aircraft meets the gust (checked by :meth:`check_scenario`)
    w20_m_s : Dryden wind at 20 ft, 0-60 m/s, or None
    turbulence : Dryden severity (light, moderate, severe) or None
    amplitudes_m_s, gradients_m, onsets_s : grid values, each under its single-value limit
    max_gust : search the largest survivable gust (a discrete gust alone, true state)
    estimator : ``ekf`` / ``ukf`` or None
    rerun : whether the runs are streamed to rerun
    chunk_size : runs per engine call, >= 1
    workers : local threads, >= 1, or None
    run_index : fly run K alone (checked against a grid by :meth:`check_run_index`)
    given : the options the user gave (CLI names without dashes, ``amplitude``,
        ``design_gust``...), so that options which contradict each other are refused
        even when one of them holds its default value
    """

    runs: int = 1
    seed: int = 0
    amplitude_m_s: float = 5.0
    gradient_m: float = 30.0
    onset_s: float = 8.0
    w20_m_s: float | None = None
    turbulence: str | None = None
    amplitudes_m_s: tuple[float, ...] = ()
    gradients_m: tuple[float, ...] = ()
    onsets_s: tuple[float, ...] = ()
    max_gust: bool = False
    estimator: str | None = None
    rerun: bool = False
    chunk_size: int = 100
    workers: int | None = None
    run_index: int | None = None
    given: frozenset[str] = frozenset()

    def campaign_options(self) -> dict[str, Any]:
        """The keyword arguments of :func:`tiltcli.sim.campaign.make_spec` this request
        gives (seed, runs, grid values, estimator)."""
        names = ("seed", "amplitudes_m_s", "gradients_m", "onsets_s", "estimator")
        return {"n_runs": self.runs, **{n: getattr(self, n) for n in names}}

    @property
    def dryden(self) -> bool:
        """Dryden turbulence rather than a discrete gust."""
        return self.turbulence is not None or self.w20_m_s is not None

    @property
    def is_grid(self) -> bool:
        return bool(self.amplitudes_m_s or self.gradients_m or self.onsets_s)

    def __post_init__(self) -> None:
        self._check_counts()
        self._check_values()
        self._check_combinations()

    def _check_counts(self) -> None:
        if not 1 <= self.runs <= RUNS_MAX:
            raise ValueError(f"--runs must be between 1 and {RUNS_MAX} (got {_short(self.runs)})")
        if not 1 <= self.chunk_size <= RUNS_MAX:
            raise ValueError(
                f"--chunk-size must be within 1-{RUNS_MAX} (got {_short(self.chunk_size)})"
            )
        if self.workers is not None and not 1 <= self.workers <= WORKERS_MAX:
            raise ValueError(
                f"--workers must be within 1-{WORKERS_MAX} (got {_short(self.workers)})"
            )

    def _check_values(self) -> None:
        if not _gradient_ok(self.gradient_m):
            raise ValueError(
                f"--gradient must be within 9-107 m (CS-25.341) (got {self.gradient_m})"
            )
        if not _amplitude_ok(self.amplitude_m_s):
            raise ValueError(
                f"--amplitude must be finite and within +-100 m/s (got {self.amplitude_m_s})"
            )
        w20 = self.w20_m_s
        if w20 is not None and not (_finite(w20) and 0.0 < w20 <= W20_MAX_M_S):
            raise ValueError(f"--w20 must be within 0-60 m/s (got {w20})")
        if self.turbulence is not None and self.turbulence not in SEVERITIES:
            raise ValueError(
                f"--turbulence must be light, moderate or severe (got {self.turbulence!r})"
            )
        if not 0 <= self.seed <= SEED_MAX:
            raise ValueError(f"--seed must be within 0-{SEED_MAX} (got {_short(self.seed)})")
        if not all(_gradient_ok(h) for h in self.gradients_m):
            raise ValueError("--gradients must all be within 9-107 m (CS-25.341)")
        bad = [a for a in self.amplitudes_m_s if not _amplitude_ok(a)]
        if bad:
            raise ValueError(f"--amplitudes must all be finite and within +-100 m/s (got {bad[0]})")
        for name, values in (
            ("--amplitudes", self.amplitudes_m_s),
            ("--gradients", self.gradients_m),
            ("--onsets", self.onsets_s),
        ):
            twice = sorted({v for v in values if values.count(v) > 1})
            if twice:  # the grid would fly identical runs and count them as evidence
                raise ValueError(
                    f"{name}: {twice[0]:g} is given more than once (the grid would fly "
                    "identical runs): give each value once"
                )
        if w20 is not None and w20 < W20_MIN_M_S:
            raise ValueError(
                f"--w20 must be at least {W20_MIN_M_S:g} m/s (got {w20:g}): weaker turbulence "
                "flies every run the same to the printed digits"
            )

    def _check_conflicts(self) -> None:
        """Options given together that cannot both hold: one line naming both."""
        given = self.given
        for a, b in CONFLICTS:
            if a in given and b in given:
                raise ValueError(f"{_flag(a)} and {_flag(b)} contradict each other: {_why(a, b)}")

    def _check_combinations(self) -> None:
        self._check_conflicts()
        if self.dryden and self.is_grid:
            raise ValueError(
                "--amplitudes/--gradients/--onsets make a discrete-gust grid; "
                "they do not combine with --turbulence"
            )
        if self.max_gust and (self.dryden or self.runs > 1 or self.is_grid):
            raise ValueError(
                "--max-gust searches a discrete gust alone: "
                "drop --turbulence, --runs and the grid options"
            )
        if self.estimator is not None and self.max_gust:
            raise ValueError("--max-gust searches with the true state: drop --estimator")
        campaign = self.runs > 1 or self.is_grid
        if self.estimator is not None and self.rerun and campaign and self.run_index is None:
            raise ValueError("--rerun with --estimator streams single runs: add --run-index K")
        if self.run_index is not None and not 0 <= self.run_index < RUNS_MAX:
            raise ValueError(
                f"--run-index must be within 0-{RUNS_MAX - 1} (got {_short(self.run_index)})"
            )
        if self.runs > 1 and not self.dryden and self.estimator is None:
            raise ValueError(
                f"--runs {self.runs} would fly the same deterministic gust {self.runs} times "
                "(nothing in it is random): add --turbulence light|moderate|severe (or "
                "--w20) for Dryden turbulence, or --estimator ekf|ukf for sensor noise; or "
                "use --amplitudes/--gradients/--onsets for a grid"
            )
        if "seed" in self.given and not self.dryden and self.estimator is None:
            raise ValueError(
                "--seed has no effect: nothing in a discrete 1-cosine gust is random; add "
                "--turbulence light|moderate|severe (or --w20), or --estimator ekf|ukf"
            )

    def check_scenario(self, duration_s: float) -> None:
        """Onset times within the scenario's run, ``0-duration_s`` (Dryden turbulence
        has no onset: it blows from the start)."""
        if not self.dryden and not 0.0 <= self.onset_s <= duration_s:
            raise ValueError(
                f"--onset must be within the run, 0-{duration_s:g} s (got {self.onset_s})"
            )
        bad = [t for t in self.onsets_s if not 0.0 <= t <= duration_s]
        if bad:
            raise ValueError(
                f"--onsets must all be within the run, 0-{duration_s:g} s (got {bad[0]})"
            )

    def check_run_index(self, total_runs: int, is_grid: bool) -> None:
        """A grid has its runs; Dryden run K exists for any K (its seed derives from the
        campaign seed and K)."""
        if self.run_index is not None and is_grid and self.run_index >= total_runs:
            raise ValueError(
                f"--run-index must be within 0-{total_runs - 1} for this grid "
                f"(got {self.run_index})"
            )


_DRYDEN_OPTIONS = ("turbulence", "w20")
_DISCRETE_OPTIONS = ("amplitude", "gradient", "onset", "direction", "design_gust")
CONFLICTS: tuple[tuple[str, str], ...] = (
    ("turbulence", "w20"),
    *((d, g) for d in _DRYDEN_OPTIONS for g in _DISCRETE_OPTIONS),
    ("amplitude", "design_gust"),
    ("amplitude", "amplitudes"),
    ("gradient", "gradients"),
    ("onset", "onsets"),
    ("max_gust", "amplitude"),
    ("max_gust", "onset"),
    ("max_gust", "run_index"),
)
"""Pairs of ``tiltcli gust`` options that contradict each other when both are given."""


_FLAGS = {"direction": "--gust-direction"}
"""Options whose flag is not their name with dashes."""


def _flag(name: str) -> str:
    return _FLAGS.get(name, "--" + name.replace("_", "-"))


def _why(a: str, b: str) -> str:
    if {a, b} == {"turbulence", "w20"}:
        return "--w20 sets the Dryden wind instead of a severity; give one"
    if a in _DRYDEN_OPTIONS:
        return f"Dryden turbulence has no {_flag(b)} (it shapes a discrete 1-cosine gust)"
    if a == "max_gust":
        return f"--max-gust searches the amplitude over onsets itself; drop {_flag(b)}"
    if b == "design_gust":
        return "--design-gust takes the CS-25.341 design amplitude; give one"
    return f"{_flag(b)} gives the grid values; drop {_flag(a)}"


def validate_campaign(
    disturbance: Any,
    *,
    duration_s: float,
    n_runs: int = 1,
    seed: int = 0,
    amplitudes_m_s: Sequence[float] = (),
    gradients_m: Sequence[float] = (),
    onsets_s: Sequence[float] = (),
    estimator: str | None = None,
    signs: Sequence[float] = (1.0,),
) -> GustRequest:
    """Check a campaign as :func:`tiltcli.sim.campaign.make_spec` receives it.

    Parameters
    ----------
    disturbance
        A :class:`tiltcli.sim.campaign.Disturbance` (or anything with its attributes:
        ``kind``, ``amplitude_m_s``, ``gradient_m``, ``onset_s``, ``severity``,
        ``w20_m_s``).
    duration_s
        The scenario's duration (onsets must lie in the run).
    n_runs, seed, amplitudes_m_s, gradients_m, onsets_s, estimator, signs
        As for ``make_spec``; ``signs`` each +1 or -1.

    Returns
    -------
    GustRequest
        The checked request.

    Raises
    ------
    ValueError
        One line, the same the CLI prints for the same mistake.
    """
    kind = getattr(disturbance, "kind", "discrete")
    if kind not in ("none", "discrete", "dryden"):
        raise ValueError(f"disturbance kind must be none, discrete or dryden (got {kind!r})")
    dryden = kind == "dryden"
    severity = getattr(disturbance, "severity", None) if dryden else None
    w20 = getattr(disturbance, "w20_m_s", None) if dryden else None
    if dryden and severity is None and w20 is None:
        raise ValueError("Dryden turbulence needs a severity or a W20 wind speed")
    if any(s not in (1.0, -1.0) for s in signs):
        raise ValueError(f"signs must each be +1 or -1 (got {tuple(signs)})")
    request = GustRequest(
        runs=n_runs,
        seed=seed,
        amplitude_m_s=getattr(disturbance, "amplitude_m_s", 5.0),
        gradient_m=getattr(disturbance, "gradient_m", 30.0),
        onset_s=getattr(disturbance, "onset_s", 8.0),
        w20_m_s=w20,
        turbulence=severity,
        amplitudes_m_s=tuple(amplitudes_m_s),
        gradients_m=tuple(gradients_m),
        onsets_s=tuple(onsets_s),
        estimator=estimator,
    )
    if kind != "none":
        request.check_scenario(duration_s)
    return request


def fault_map_times(span_s: float, every_s: float) -> int:
    """How many failure times ``--every`` gives over ``span_s`` (as
    :func:`tiltcli.sim.faults.failure_times` lays them)."""
    return math.floor(span_s / every_s + 1e-9) + 1


def check_fault_map(n_units: int, span_s: float, every_s: float, replicates: int = 0) -> int:
    """The runs a fault map flies (see :data:`FAULT_MAP_RUNS_MAX`), refused past the
    budget before any is flown: ``n_units`` units, failure times every ``every_s`` over
    ``span_s`` (the conversion and ``--after``), ``replicates`` turbulent replicates.

    Raises
    ------
    ValueError
        ``--every``/``--runs`` (or both) with the count and the limit.
    """
    if not (_finite(every_s) and every_s > 0):
        raise ValueError(f"--every must be a positive number of seconds (got {every_s})")
    if not 0 <= replicates <= RUNS_MAX:
        raise ValueError(f"--runs must be between 1 and {RUNS_MAX} (got {_short(replicates)})")
    times = fault_map_times(span_s, every_s)
    cells = n_units * times
    runs = 2 * cells + 1 + replicates * (3 * cells + 1)
    if runs > FAULT_MAP_RUNS_MAX:
        what = f"--every {every_s:g} s gives {times} failure times x {n_units} units"
        if replicates:
            what += f", x --runs {replicates} in turbulence"
        raise ValueError(
            f"{what}: {runs:,} runs to fly, more than the {FAULT_MAP_RUNS_MAX:,} a fault map "
            "may (give a larger --every, fewer --units or a smaller --runs)"
        )
    return runs


@dataclass(frozen=True)
class SweepRequest:
    """A tilt-rate sweep: ``count`` rates evenly spaced in ``[rate_min, rate_max]`` deg/s."""

    rate_min_deg_s: float = 2.0
    rate_max_deg_s: float = 20.0
    count: int = 25

    def __post_init__(self) -> None:
        lo, hi, n = self.rate_min_deg_s, self.rate_max_deg_s, self.count
        if isinstance(n, bool) or not isinstance(n, int):
            raise TypeError(f"--runs must be a whole number (got {_short(n)})")
        if not (_finite(lo) and _finite(hi) and 0 < lo <= hi) or not 1 <= n <= SWEEP_COUNT_MAX:
            raise ValueError(
                f"need 0 < --min <= --max and 1 <= --runs <= {SWEEP_COUNT_MAX} "
                f"(got --min {lo}, --max {hi}, --runs {n})"
            )
        if lo == hi and n > 1:
            raise ValueError(
                f"--min and --max are both {lo:g} deg/s: --runs {n} would fly the same rate "
                f"{n} times (give --runs 1, or a wider range)"
            )
        if n == 1 and lo != hi:
            raise ValueError(
                f"--runs 1 flies --min alone ({lo:g} deg/s) and leaves --max {hi:g} unused: "
                "give --runs 2 or more, or --max equal to --min"
            )


def validate_sweep(rate_min_deg_s: float, rate_max_deg_s: float, count: int) -> SweepRequest:
    """Check a tilt-rate sweep (see :class:`SweepRequest`); raises ValueError."""
    return SweepRequest(rate_min_deg_s, rate_max_deg_s, count)
