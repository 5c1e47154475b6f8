"""tiltcli from Python: the CLI's commands as functions returning result objects.

Every function validates its arguments as the command does and raises an exception
whose message is the line the command prints after ``error:``: a bad configuration is a
:class:`tiltcli.config.ConfigError` (one line per problem), a bad argument a
``ValueError``, a missing trim a :class:`tiltcli.physics.trim.TrimError`. Results are
the same numbers the commands write, to the byte (``Run.save`` writes the run directory
of ``tiltcli simulate``).

=====================  ========================================  ==========================
function               command                                   returns
=====================  ========================================  ==========================
:func:`load_config`    ``--config FILE --set key=value``         ``Config`` (or ``Setup``)
:func:`simulate`       ``simulate helicopter|fixed-wing|...``    :class:`Run`
:func:`corridor`       ``corridor``                              :class:`CorridorResult`
:func:`tune_check`     ``tune-check``                            :class:`TuneCheck`
:func:`campaign`       ``gust``                                  :class:`CampaignResult`
:func:`sweep`          ``sweep tilt-rate``                       :class:`SweepResult`
:func:`linearise`      ``linearise``                             ``LinearModel``
=====================  ========================================  ==========================

Examples
--------
>>> import tiltcli
>>> cfg = tiltcli.load_config(overrides=["control.tilt_gain_per_s=1.2"])
>>> cfg.control.tilt_gain_per_s
1.2
>>> run = tiltcli.simulate("transition", cfg)
>>> run.status, run.metrics["transition_time_s"] < 14.0
('ok', True)

Heavy modules (numba, scipy, pandas, python-control) are imported inside the functions
that need them: ``import tiltcli`` stays as light as the CLI's start-up.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, overload

from tiltcli._api_names import API_NAMES

if TYPE_CHECKING:
    import pandas as pd

    from tiltcli.config.schema import Config, Scenario
    from tiltcli.sim.linear_model import LinearModel

__all__ = list(API_NAMES)

KINDS = {"helicopter": "step", "fixed-wing": "step", "transition": "transition"}
MODELS = ("exact", "paper")
DIRECTIONS = ("forward", "back")
ESTIMATORS = (None, "none", "ekf", "ukf")


class Setup(NamedTuple):
    """A validated config with the scenario it flies (:func:`load_config` with a
    ``scenario``)."""

    config: Config
    scenario: Scenario


@overload
def load_config(
    path: str | Path | None = None, overrides: Sequence[str] = (), scenario: None = None
) -> Config: ...
@overload
def load_config(
    path: str | Path | None, overrides: Sequence[str], scenario: str | Path
) -> Setup: ...
@overload
def load_config(
    path: str | Path | None = None, overrides: Sequence[str] = (), *, scenario: str | Path
) -> Setup: ...
def load_config(
    path: str | Path | None = None,
    overrides: Sequence[str] = (),
    scenario: str | Path | None = None,
) -> Config | Setup:
    """Load and validate an aircraft config, as ``--config`` and ``--set`` do.

    Parameters
    ----------
    path : aircraft TOML file; the shipped Kirst-Wang 12 t aircraft when None
    overrides : ``dotted.key=value`` strings (TOML literals), the CLI's ``--set``
    scenario : a shipped scenario name (``helicopter``, ``fixed-wing``, ``transition``,
        ``back-transition``) or a scenario TOML file; then ``scenario.*`` overrides apply
        to it and a :class:`Setup` (config, scenario) is returned

    Raises
    ------
    tiltcli.config.ConfigError
        One line per problem (``str(exc)``), the lines ``--set`` would print.

    Examples
    --------
    >>> import tiltcli
    >>> tiltcli.load_config().aircraft.mass_kg
    12000.0
    >>> tiltcli.load_config(overrides=["aircraft.mass_kg=-5"])
    Traceback (most recent call last):
    ...
    tiltcli.config.loader.ConfigError: aircraft.mass_kg: Input should be greater than 0 (got -5)
    >>> setup = tiltcli.load_config(scenario="transition")
    >>> setup.scenario.kind
    'transition'
    """
    from tiltcli.config import load

    cfg, scn = load(None if path is None else Path(path), scenario, list(overrides))
    if scenario is None:
        return cfg
    assert scn is not None
    return Setup(cfg, scn)


def _config(config: Config | Setup | str | Path | None) -> Config:
    if config is None or isinstance(config, str | Path):
        return load_config(config)
    return config.config if isinstance(config, Setup) else config


def _check_choice(name: str, value: Any, choices: Sequence[Any]) -> None:
    if value not in choices:
        shown = ", ".join(str(c) for c in choices if c is not None)
        raise ValueError(f"unknown {name} {value!r} (expected one of {shown})")


def _scenario_name(kind: str, direction: str) -> str:
    if kind == "transition":
        return "transition" if direction == "forward" else "back-transition"
    return kind


def _paper_model(config: Config) -> Config:
    from tiltcli.config.loader import with_updates
    from tiltcli.sim.flight import PAPER_MODEL

    return with_updates(config, dict(PAPER_MODEL))


@dataclass
class Run:
    """One ``tiltcli simulate`` run: tables, metrics and the paper's claims.

    Attributes
    ----------
    kind : helicopter, fixed-wing or transition
    config, scenario : what was flown (the paper model applied when ``model="paper"``)
    tables : one dict of column arrays per run (output units: :mod:`tiltcli.sim.columns`)
    labels : the label of each run (a step scenario flies two: altitude, pitch)
    metrics : the dict ``metrics.json`` holds (non-finite numbers as None)
    """

    kind: str
    config: Config
    scenario: Scenario
    tables: list[dict[str, Any]]
    labels: list[str]
    metrics: dict[str, Any]
    ok: bool
    estimator: str = "none"
    sensor_seed: int = 0

    @property
    def status(self) -> str:
        """``ok`` or ``diverged`` (the CLI exits 3 on ``diverged``)."""
        return str(self.metrics["status"])

    @property
    def claims(self) -> list[dict[str, Any]]:
        """The conversion claims (paper 7.3-7.8 and past it) against this run, as the
        CLI's claims table (:func:`tiltcli.sim.claims.check_claims`); empty for steps."""
        from tiltcli.sim.claims import check_claims

        return check_claims(self.metrics) if self.kind == "transition" else []

    def to_pandas(self) -> pd.DataFrame:
        """All runs in one DataFrame: a ``run`` column (int), then the columns of
        :mod:`tiltcli.sim.columns` in their order (``time_s`` in seconds from each run's
        start, ``mode`` as a string), then any estimator columns. Units (and the run
        labels) are in ``df.attrs["units"]`` (``attrs["labels"]``). Needs pandas.

        Examples
        --------
        >>> import tiltcli
        >>> df = tiltcli.simulate("helicopter").to_pandas()
        >>> df.columns[:4].tolist(), df.attrs["units"]["altitude_m"]
        (['run', 'time_s', 'x_m', 'altitude_m'], 'm')
        >>> sorted(df["run"].unique().tolist()), df.attrs["labels"]
        ([0, 1], ['altitude step', 'pitch step'])
        """
        return tables_to_pandas(self.tables, self.labels)

    def save(self, path: str | Path) -> Path:
        """Write the run directory ``tiltcli simulate`` writes (run.json, config.toml,
        timeseries.csv, metrics.json) with the command's own writers: config.toml,
        metrics.json and timeseries.csv are byte-identical to the command's; run.json
        differs in ``created_utc`` (and ``command`` is taken from ``sys.argv`` as the
        CLI does: ``tiltcli`` when not run as the script). Rerun and report outputs are
        not written. Returns the directory."""
        return _save_simulate_run_dir(Path(path), self)


def tables_to_pandas(tables: Sequence[dict[str, Any]], labels: Sequence[str]) -> pd.DataFrame:
    """Stack per-run column tables into one DataFrame (see :meth:`Run.to_pandas`)."""
    import numpy as np
    import pandas as pd

    from tiltcli.sim import columns as COL

    order = [c.name for c in COL.COLUMNS] + [c.name for c in COL.ESTIMATE_COLUMNS]
    names = [n for n in order if n in tables[0]]
    parts = []
    for k, tb in enumerate(tables):
        n = len(tb["time_s"])
        data: dict[str, Any] = {"run": np.full(n, k, dtype=np.int64)}
        for name in names:
            col = np.asarray(tb[name])
            data[name] = col.astype(str) if name == "mode" else col.astype(float)
        parts.append(pd.DataFrame(data))
    df = pd.concat(parts, ignore_index=True)
    df.attrs["units"] = {"run": "-", **{n: COL.unit_of(n) for n in names}}
    df.attrs["labels"] = list(labels)
    return df


def _save_simulate_run_dir(path: Path, run: Run) -> Path:
    """SHIM: the file writes of ``tiltcli.cli.simulate._execute``, line for line (the CLI
    does not expose them as a function yet; it should, and this should call it)."""
    from tiltcli.cli.common import run_identity
    from tiltcli.cli.simulate import settings_text
    from tiltcli.config import to_toml
    from tiltcli.outputs.writers import RunDir, timeseries_csv

    rd = RunDir(path)
    try:
        rd.write_json(
            "run.json",
            run_identity(
                run.scenario.kind,
                run.config,
                run.scenario,
                runs=[{"run": k, "label": lab} for k, lab in enumerate(run.labels)],
            ),
        )
        settings = settings_text(run.estimator, "compiled", run.sensor_seed)
        rd.write_text("config.toml", to_toml(run.config, run.scenario) + settings)
        extra = sorted(c for c in run.tables[0] if c.startswith("est_"))
        rd.write_text("timeseries.csv", timeseries_csv(run.tables, extra=extra))
        rd.write_json("metrics.json", run.metrics)
    except BaseException:
        rd.abort()
        raise
    return rd.commit()


def simulate(
    kind: str,
    config: Config | Setup | str | Path | None = None,
    *,
    model: str = "exact",
    direction: str = "forward",
    estimator: str | None = None,
    seed: int = 0,
) -> Run:
    """Fly a scenario, as ``tiltcli simulate KIND`` does.

    Parameters
    ----------
    kind : ``helicopter`` (tilt 90 deg: 100 m altitude step, 6 deg pitch step, paper
        6.1), ``fixed-wing`` (tilt 0 deg, the same steps) or ``transition`` (the
        conversion, 7.3)
    config : a ``Config``, a :class:`Setup` (its scenario is flown, ``direction`` is not
        used), a TOML path, or None (the shipped aircraft and the kind's shipped scenario)
    model : ``exact`` or ``paper`` (the paper's linear g(tau), h(tau) and zero
        flight-path angle: :data:`tiltcli.sim.flight.PAPER_MODEL`)
    direction : ``forward`` (hover to aeroplane) or ``back``; transitions only
    estimator : None, ``ekf`` or ``ukf``: feed the controller a filterpy estimate from
        noisy sensors; ``seed`` is the sensor-noise seed (``--sensor-seed``)

    Returns
    -------
    Run
        Diverged runs are returned, not raised: check ``run.status`` (the CLI exits 3).

    Examples
    --------
    >>> import tiltcli
    >>> run = tiltcli.simulate("transition")
    >>> [c["metric"] for c in run.claims if not c["pass"]]
    []
    >>> tiltcli.simulate("hover")
    Traceback (most recent call last):
    ...
    ValueError: unknown kind 'hover' (expected one of helicopter, fixed-wing, transition)
    """
    from tiltcli.sim.flight import fly

    _check_choice("kind", kind, tuple(KINDS))
    _check_choice("model", model, MODELS)
    _check_choice("direction", direction, DIRECTIONS)
    _check_choice("estimator", estimator, ESTIMATORS)
    if direction != "forward" and kind != "transition":
        raise ValueError(f"direction applies to the transition, not to {kind!r}")
    if isinstance(config, Setup):
        cfg, scn = config.config, config.scenario
    else:
        cfg, scn = _config(config), load_config(scenario=_scenario_name(kind, direction)).scenario
    if scn.kind != KINDS[kind]:
        raise ValueError(f"scenario.kind is {scn.kind!r} but this command flies {KINDS[kind]!r}")
    if model == "paper":
        cfg = _paper_model(cfg)
    est = estimator or "none"
    flight = fly(cfg, scn, est, seed)
    from tiltcli.outputs.writers import dumps_json

    metrics = json.loads(dumps_json(flight.metrics))
    return Run(kind, cfg, scn, flight.tables, flight.labels, metrics, flight.ok, est, seed)


def _check_altitude(altitude_m: float) -> None:
    if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= 20000.0):
        raise ValueError(f"--altitude-m must be within 0-20000 m (got {altitude_m})")


@dataclass
class CorridorResult:
    """The conversion corridor (paper section 4, Figure 2) and whether the tilt schedule
    stays inside it (5.1): ``violations`` lists where it does not."""

    corridor: Any
    violations: list[Any]
    config: Config = field(repr=False)

    @property
    def schedule_inside(self) -> bool:
        return not self.violations

    def to_dict(self) -> dict[str, Any]:
        """The content of the command's ``corridor.json`` (its own function,
        :func:`tiltcli.cli.corridor.corridor_json`; non-finite numbers as None)."""
        from tiltcli.cli.corridor import corridor_json
        from tiltcli.outputs.writers import dumps_json

        data = corridor_json(self.corridor, self.config, self.violations)
        return dict(json.loads(dumps_json(data)))


def corridor(
    config: Config | Setup | str | Path | None = None, altitude_m: float = 0.0
) -> CorridorResult:
    """The conversion corridor at ``altitude_m``, as ``tiltcli corridor``.

    Raises ``ValueError`` for a bad altitude or an empty corridor (the CLI's messages).
    A schedule leaving the corridor is returned in ``violations`` (``schedule_inside``
    False), where the command exits 2 after writing its run directory.

    Examples
    --------
    >>> import tiltcli
    >>> res = tiltcli.corridor()
    >>> res.schedule_inside, float(res.corridor.speed_m_s[0])
    (True, 0.0)
    """
    from tiltcli.physics import corridor as phys

    cfg = _config(config)
    _check_altitude(altitude_m)
    cor = phys.compute_corridor(cfg, altitude_m)
    phys.check_not_empty(cor, cfg)
    return CorridorResult(cor, list(phys.schedule_inside(cor, cfg)), cfg)


@dataclass
class TuneCheck:
    """``tune-check``: ``entries`` as ``tune-check.json``, ``summary`` as its
    ``metrics.json``, ``stable`` its verdict (exit code 0 or 1)."""

    entries: list[dict[str, Any]]
    summary: dict[str, Any]
    stable: bool

    @property
    def exit_code(self) -> int:
        return 0 if self.stable else 1

    def margins_table(self) -> list[dict[str, Any]]:
        """One row per design point and loop: gain, phase and delay margins."""
        from tiltcli.sim.tunecheck import margin_rows

        return margin_rows(self.entries)


def tune_check(
    config: Config | Setup | str | Path | None = None,
    altitude_m: float = 300.0,
    *,
    ideal_only: bool = False,
) -> TuneCheck:
    """Routh-Hurwitz checks of every gain set (Eq. 10), the Jury and spectral-radius
    check of the linearised sampled closed loop at every design point (5.10), and the
    loop margins there, as ``tiltcli tune-check``.

    Examples
    --------
    >>> import tiltcli
    >>> tc = tiltcli.tune_check()
    >>> tc.stable, tc.exit_code
    (True, 0)
    >>> row = tc.margins_table()[-1]
    >>> row["design_point"], row["loop"], row["phase_margin_deg"] > 0
    ('aeroplane', 'tilt', True)
    """
    from tiltcli.sim import tunecheck as T

    cfg = _config(config)
    _check_altitude(altitude_m)
    entries = T.ideal_entries(cfg)
    if not ideal_only:
        entries += T.closed_loop_entries(cfg, altitude_m)
    return TuneCheck(entries, T.summary(entries), T.all_stable(entries))


@dataclass
class CampaignResult:
    """A gust or turbulence campaign (``tiltcli gust``): ``rows`` as ``runs.csv`` (one
    dict per run), ``summary`` as ``summary.json``, the ``spec`` that re-flies it."""

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    spec: Any = field(repr=False)

    def to_pandas(self) -> pd.DataFrame:
        """The runs table, one row per run, sorted by run."""
        import pandas as pd

        return pd.DataFrame(self.rows)


def _check_campaign(
    runs: int, gradient_m: float, amplitude_m_s: float, w20_m_s: float | None, seed: int
) -> None:
    """The ``tiltcli gust`` argument checks, with its messages."""
    if runs < 1 or runs > 1_000_000:
        raise ValueError(f"--runs must be between 1 and 1000000 (got {runs})")
    if not 9.0 <= gradient_m <= 107.0:
        raise ValueError(f"--gradient must be within 9-107 m (CS-25.341) (got {gradient_m})")
    if not math.isfinite(amplitude_m_s) or abs(amplitude_m_s) > 100.0:
        raise ValueError(f"--amplitude must be finite and within +-100 m/s (got {amplitude_m_s})")
    if w20_m_s is not None and not (0.0 < w20_m_s <= 60.0):
        raise ValueError(f"--w20 must be within 0-60 m/s (got {w20_m_s})")
    if seed < 0:
        raise ValueError(f"--seed must be non-negative (got {seed})")


def campaign(
    config: Config | Setup | str | Path | None = None,
    *,
    scenario: str = "transition",
    turbulence: str | None = None,
    w20_m_s: float | None = None,
    amplitude_m_s: float = 5.0,
    gradient_m: float = 30.0,
    onset_s: float = 8.0,
    direction: str = "vertical",
    runs: int = 1,
    seed: int = 0,
    amplitudes_m_s: Sequence[float] = (),
    gradients_m: Sequence[float] = (),
    onsets_s: Sequence[float] = (),
    workers: int = 1,
    chunk_size: int = 100,
) -> CampaignResult:
    """A gust campaign, as ``tiltcli gust``: a discrete 1-cosine gust (CS-25.341), a
    grid of them (``amplitudes_m_s`` x ``gradients_m`` x ``onsets_s``) or Dryden
    turbulence (``turbulence`` light/moderate/severe or ``w20_m_s``, ``runs`` seeds).
    A :class:`Setup` passed as ``config`` brings its own scenario.

    Examples
    --------
    >>> import tiltcli
    >>> res = tiltcli.campaign(amplitudes_m_s=[2.0, 4.0])
    >>> res.to_pandas()[["run", "amplitude_m_s", "status"]].values.tolist()
    [[0, 2.0, 'ok'], [1, 4.0, 'ok']]
    >>> res.summary["runs"], res.summary["p_diverged"]
    (2, 0.0)
    """
    from tiltcli.sim import campaign as C

    _check_campaign(runs, gradient_m, amplitude_m_s, w20_m_s, seed)
    if any(not 9.0 <= h <= 107.0 for h in gradients_m):
        raise ValueError("--gradients must all be within 9-107 m (CS-25.341)")
    dryden = turbulence is not None or w20_m_s is not None
    grid = (tuple(amplitudes_m_s), tuple(gradients_m), tuple(onsets_s))
    if dryden and any(grid):
        raise ValueError(
            "--amplitudes/--gradients/--onsets make a discrete-gust grid; "
            "they do not combine with --turbulence"
        )
    _check_choice("direction", direction, ("vertical", "horizontal"))
    if isinstance(config, Setup):
        cfg, scn = config
    else:
        cfg, scn = _config(config), load_config(scenario=scenario).scenario
    if onset_s < 0 or onset_s > scn.duration_s:
        raise ValueError(f"--onset must be within the run, 0-{scn.duration_s:g} s (got {onset_s})")
    dist = C.Disturbance(
        kind="dryden" if dryden else "discrete",
        direction=direction,  # type: ignore[arg-type]
        amplitude_m_s=amplitude_m_s,
        gradient_m=gradient_m,
        onset_s=onset_s,
        severity=turbulence,
        w20_m_s=w20_m_s,
    )
    spec = C.make_spec(
        cfg,
        scn,
        dist,
        seed=seed,
        n_runs=runs,
        amplitudes_m_s=grid[0],
        gradients_m=grid[1],
        onsets_s=grid[2],
    )
    rows = C.run_local(spec, chunk_size, workers)
    return CampaignResult(rows, C.summarise(rows, spec), spec)


@dataclass
class SweepResult:
    """The tilt-rate sweep (paper 8.3): one row per rate, the fastest within limits."""

    rates_deg_s: Any
    rows: list[dict[str, Any]]
    fastest_within_limits: dict[str, Any] | None

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.rows)


def sweep(
    config: Config | Setup | str | Path | None = None,
    *,
    rate_min_deg_s: float = 2.0,
    rate_max_deg_s: float = 20.0,
    count: int = 25,
) -> SweepResult:
    """The conversion at ``count`` tilt-rate limits from ``rate_min_deg_s`` to
    ``rate_max_deg_s``, as ``tiltcli sweep tilt-rate`` (one batched engine call).

    Examples
    --------
    >>> import tiltcli
    >>> res = tiltcli.sweep(rate_min_deg_s=8.0, rate_max_deg_s=12.0, count=3)
    >>> [r["tilt_rate_deg_s"] for r in res.rows]
    [8.0, 10.0, 12.0]
    """
    import numpy as np

    from tiltcli.sim.sweep import tilt_rate_sweep

    if not (0 < rate_min_deg_s <= rate_max_deg_s) or count < 1 or count > 10000:
        raise ValueError(
            f"need 0 < --min <= --max and 1 <= --runs <= 10000 "
            f"(got --min {rate_min_deg_s}, --max {rate_max_deg_s}, --runs {count})"
        )
    if isinstance(config, Setup):
        cfg, scn = config
    else:
        cfg, scn = _config(config), load_config(scenario="transition").scenario
    res = tilt_rate_sweep(cfg, scn, np.linspace(rate_min_deg_s, rate_max_deg_s, count))
    return SweepResult(res.rates_deg_s, res.rows, res.fastest_within_limits)


def linearise(
    config: Config | Setup | str | Path | None = None,
    *,
    speed_m_s: float,
    tilt_deg: float,
    altitude_m: float,
) -> LinearModel:
    """Trim at (speed, tilt, altitude), the linear plant and each loop broken at its
    controller output with gain, phase and delay margins, as ``tiltcli linearise``
    (:mod:`tiltcli.sim.linear_model`). ``.to_control()`` is a python-control
    ``StateSpace``; ``.save_json`` / ``.save_mat`` export it.

    Examples
    --------
    >>> import tiltcli
    >>> lm = tiltcli.linearise(speed_m_s=0.0, tilt_deg=90.0, altitude_m=300.0)
    >>> m = lm.loops["altitude"].margins
    >>> m.closed_loop_stable, round(m.phase_margin_deg)
    (True, 80)
    >>> lm.to_control().nstates
    7
    >>> tiltcli.linearise(speed_m_s=float("nan"), tilt_deg=0.0, altitude_m=300.0)
    Traceback (most recent call last):
    ...
    ValueError: --speed-m-s must be finite and >= 0 (got nan)
    """
    from tiltcli.sim import linear_model as LM

    LM.check_condition(speed_m_s, tilt_deg, altitude_m)
    return LM.linearise(_config(config), speed_m_s, tilt_deg, altitude_m)


def export(run_dir: str | Path, to: str = "parquet") -> list[Path]:
    """Write a run directory's tables in another form, into it, as ``tiltcli export``:
    ``parquet`` (timeseries.parquet / runs.parquet, units in the schema), ``csv-per-run``
    (timeseries-000.csv ..., one per run for PlotJuggler) or ``mat`` (timeseries.mat,
    one struct per run, or runs.mat). Made from the CSV tiltcli wrote there: the same
    numbers to the bit. Returns the files written.

    Raises
    ------
    ValueError
        Not a tiltcli run directory, nothing to export, a file in the way that tiltcli
        did not write (nothing written), an unknown ``to`` or pyarrow missing (the
        CLI's messages).

    Examples
    --------
    >>> import tempfile, pandas as pd, tiltcli
    >>> folder = tiltcli.simulate("helicopter").save(tempfile.mkdtemp() + "/run")
    >>> [p.name for p in tiltcli.export(folder, "parquet")]
    ['timeseries.parquet']
    >>> pd.read_parquet(folder / "timeseries.parquet")["run"].unique().tolist()
    [0, 1]
    """
    from tiltcli.outputs.export import export_run_dir

    return export_run_dir(run_dir, to)
