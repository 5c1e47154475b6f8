"""``tune-check`` as a library: Routh-Hurwitz of every gain set, the sampled closed
loop at every design point, the loop margins."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tiltcli.app.common import run_identity, write_identity
from tiltcli.app.config import as_config
from tiltcli.app.corridor import check_altitude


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

    def write(self, rd: Any, config: Any) -> None:
        """run.json, config.toml, tune-check.json, metrics.json and poles.png/.svg into
        the open run directory ``rd``."""
        from tiltcli.config import to_toml
        from tiltcli.outputs.poles_plot import plot_poles

        write_identity(rd, run_identity("tune-check", config, runs=[]), to_toml(config, None))
        rd.write_json("tune-check.json", self.entries)
        rd.write_json("metrics.json", self.summary)
        title = f"{config.aircraft.name}: tune-check poles"
        plot_poles(self.entries, title, rd.file("poles.png"), rd.file("poles.svg"))


def tune_check(
    config: Any = None,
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

    cfg = as_config(config)
    check_altitude(altitude_m)
    entries = T.ideal_entries(cfg)
    if not ideal_only:
        entries += T.closed_loop_entries(cfg, altitude_m)
    return TuneCheck(entries, T.summary(entries), T.all_stable(entries))
