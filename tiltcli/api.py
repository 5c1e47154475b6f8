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

from tiltcli._api_names import API_NAMES
from tiltcli.app.campaign import CampaignResult as CampaignResult
from tiltcli.app.campaign import campaign as campaign
from tiltcli.app.config import Setup as Setup
from tiltcli.app.config import load_config as load_config
from tiltcli.app.corridor import CorridorResult as CorridorResult
from tiltcli.app.corridor import corridor as corridor
from tiltcli.app.errors import UsageError as UsageError
from tiltcli.app.export import export as export
from tiltcli.app.linearise import linearise as linearise
from tiltcli.app.simulate import Run as Run
from tiltcli.app.simulate import simulate as simulate
from tiltcli.app.sweep import SweepResult as SweepResult
from tiltcli.app.sweep import sweep as sweep
from tiltcli.app.tune import TuneCheck as TuneCheck
from tiltcli.app.tune import tune_check as tune_check

__all__ = list(API_NAMES)  # every name above (a test holds the two equal)
