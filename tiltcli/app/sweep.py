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


def sweep(
    config: Any = None,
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

    from tiltcli.sim.requests import validate_sweep
    from tiltcli.sim.sweep import tilt_rate_sweep

    try:
        validate_sweep(rate_min_deg_s, rate_max_deg_s, count)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cfg, scn = config_and_scenario(config, "transition")
    res = tilt_rate_sweep(cfg, scn, np.linspace(rate_min_deg_s, rate_max_deg_s, count))
    return SweepResult(res.rates_deg_s, res.rows, res.fastest_within_limits)
