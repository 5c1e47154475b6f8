"""tiltcli from Python: the CLI's commands as functions returning result objects.

Every function validates its arguments as the command does and raises an exception
whose message is the line the command prints after ``error:``: a bad configuration is a
:class:`tiltcli.config.ConfigError` (one line per problem), a bad argument or a missing
trim a :class:`tiltcli.app.errors.UsageError` (a ``ValueError``). Results are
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

The functions live in :mod:`tiltcli.app`, one module per command, which the CLI calls
too; this module only gathers them. Heavy modules (numba, scipy, pandas,
python-control) are imported inside the functions that need them: ``import tiltcli``
stays as light as the CLI's start-up.
"""

from __future__ import annotations

from tiltcli.app.campaign import CampaignResult, campaign
from tiltcli.app.config import Setup, load_config
from tiltcli.app.corridor import CorridorResult, corridor
from tiltcli.app.errors import UsageError
from tiltcli.app.export import export
from tiltcli.app.linearise import linearise
from tiltcli.app.simulate import Run, simulate
from tiltcli.app.sweep import SweepResult, sweep
from tiltcli.app.tune import TuneCheck, tune_check

__all__ = [  # the same names as tiltcli._api_names.API_NAMES (a test holds them equal)
    "CampaignResult",
    "CorridorResult",
    "Run",
    "Setup",
    "SweepResult",
    "TuneCheck",
    "UsageError",
    "campaign",
    "corridor",
    "export",
    "linearise",
    "load_config",
    "simulate",
    "sweep",
    "tune_check",
]
