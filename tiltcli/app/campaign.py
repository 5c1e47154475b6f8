"""``gust`` as a library: discrete gusts, grids of them and Dryden turbulence campaigns."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from tiltcli.app.config import config_and_scenario
from tiltcli.app.errors import UsageError
from tiltcli.app.simulate import check_choice

if TYPE_CHECKING:
    import pandas as pd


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


def check_campaign(
    runs: int, gradient_m: float, amplitude_m_s: float, w20_m_s: float | None, seed: int
) -> None:
    """The ``tiltcli gust`` argument checks, with its messages."""
    if runs < 1 or runs > 1_000_000:
        raise UsageError(f"--runs must be between 1 and 1000000 (got {runs})")
    if not 9.0 <= gradient_m <= 107.0:
        raise UsageError(f"--gradient must be within 9-107 m (CS-25.341) (got {gradient_m})")
    if not math.isfinite(amplitude_m_s) or abs(amplitude_m_s) > 100.0:
        raise UsageError(f"--amplitude must be finite and within +-100 m/s (got {amplitude_m_s})")
    if w20_m_s is not None and not (0.0 < w20_m_s <= 60.0):
        raise UsageError(f"--w20 must be within 0-60 m/s (got {w20_m_s})")
    if seed < 0:
        raise UsageError(f"--seed must be non-negative (got {seed})")


def campaign(
    config: Any = None,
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

    check_campaign(runs, gradient_m, amplitude_m_s, w20_m_s, seed)
    if any(not 9.0 <= h <= 107.0 for h in gradients_m):
        raise UsageError("--gradients must all be within 9-107 m (CS-25.341)")
    dryden = turbulence is not None or w20_m_s is not None
    grid = (tuple(amplitudes_m_s), tuple(gradients_m), tuple(onsets_s))
    if dryden and any(grid):
        raise UsageError(
            "--amplitudes/--gradients/--onsets make a discrete-gust grid; "
            "they do not combine with --turbulence"
        )
    check_choice("direction", direction, ("vertical", "horizontal"))
    cfg, scn = config_and_scenario(config, scenario)
    if onset_s < 0 or onset_s > scn.duration_s:
        raise UsageError(f"--onset must be within the run, 0-{scn.duration_s:g} s (got {onset_s})")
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
