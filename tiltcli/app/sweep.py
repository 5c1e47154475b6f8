"""``sweep tilt-rate`` as a library: the conversion at many tilt-rate limits (paper 8.3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from tiltcli.app.config import config_and_scenario
from tiltcli.app.errors import UsageError

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class SweepResult:
    """The tilt-rate sweep (paper 8.3): one row per rate, the fastest within limits."""

    rates_deg_s: Any
    rows: list[dict[str, Any]]
    fastest_within_limits: dict[str, Any] | None

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.rows)


def fly_sweep(
    cfg: Any,
    scn: Any,
    rates_deg_s: Any,
    progress: Any = None,
    keep_result: bool = False,
) -> Any:
    """Fly the conversion at each tilt-rate limit (:func:`tiltcli.sim.sweep.tilt_rate_sweep`)
    in parts of about :data:`tiltcli.sim.campaign.PART_S` each, so that Ctrl-C and SIGTERM
    are answered between two parts (a run does not depend on the runs batched with it: the
    rows are those of one call). ``progress(n)`` is told of each part's ``n`` rates;
    ``keep_result``: the recorded runs too (joined; for the rerun recording), else the
    result holds none (``result`` None: the memory of one part at a time)."""
    import dataclasses

    import numpy as np

    from tiltcli.sim import campaign as C
    from tiltcli.sim import sweep as W

    rates = np.asarray(rates_deg_s, float)
    results: list[Any] = []

    def fly(part: list[float]) -> list[dict[str, Any]]:
        flown = W.tilt_rate_sweep(cfg, scn, np.asarray(part))
        if keep_result:
            results.append(flown.result)
        return flown.rows

    rows = C.in_parts(fly, list(rates), progress=progress)
    ok_rows = [r for r in rows if r["within_limits"]]
    fastest = min(ok_rows, key=lambda r: float(r["transition_time_s"])) if ok_rows else None
    joined = None
    if results:
        first = results[0]
        joined = dataclasses.replace(
            first,
            data=np.concatenate([r.data for r in results]),
            status=np.concatenate([r.status for r in results]),
            t_stop_s=np.concatenate([r.t_stop_s for r in results]),
            labels=[label for r in results for label in r.labels],
            summary=None if first.summary is None else np.concatenate([r.summary for r in results]),
        )
    return W.SweepResult(rates, rows, fastest, joined)


def sweep(
    config: Any = None,
    *,
    rate_min_deg_s: float = 2.0,
    rate_max_deg_s: float = 20.0,
    count: int = 25,
) -> SweepResult:
    """The conversion at ``count`` tilt-rate limits from ``rate_min_deg_s`` to
    ``rate_max_deg_s``, as ``tiltcli sweep tilt-rate`` (batched engine calls,
    :func:`fly_sweep`).

    Examples
    --------
    >>> import tiltcli
    >>> res = tiltcli.sweep(rate_min_deg_s=8.0, rate_max_deg_s=12.0, count=3)
    >>> [r["tilt_rate_deg_s"] for r in res.rows]
    [8.0, 10.0, 12.0]
    """
    import numpy as np

    from tiltcli.sim.requests import validate_sweep

    try:
        validate_sweep(rate_min_deg_s, rate_max_deg_s, count)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cfg, scn = config_and_scenario(config, "transition")
    res = fly_sweep(cfg, scn, np.linspace(rate_min_deg_s, rate_max_deg_s, count))
    return SweepResult(res.rates_deg_s, res.rows, res.fastest_within_limits)
