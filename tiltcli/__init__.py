"""tiltcli: tiltrotor mode-transition control analysis (Kirst & Wang).

The Python API (:mod:`tiltcli.api`) is reached from here, loaded on first use so that
``import tiltcli`` (and the CLI's start-up) imports neither numba, scipy, pandas nor
python-control::

    import tiltcli
    run = tiltcli.simulate("transition")
    df = run.to_pandas()
"""

from typing import TYPE_CHECKING as _TYPE_CHECKING
from typing import Any as _Any

from tiltcli._api_names import API_NAMES as _API_NAMES
from tiltcli._version import __version__ as __version__

#: names of :mod:`tiltcli.api` available as ``tiltcli.<name>``
API = _API_NAMES

if _TYPE_CHECKING:
    from tiltcli.api import (  # noqa: F401
        CampaignResult,
        CorridorResult,
        Run,
        Setup,
        SweepResult,
        TuneCheck,
        campaign,
        corridor,
        linearise,
        load_config,
        simulate,
        sweep,
        tune_check,
    )


def __getattr__(name: str) -> _Any:
    if name in API:
        from tiltcli import api

        return getattr(api, name)
    raise AttributeError(f"module 'tiltcli' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *API])
