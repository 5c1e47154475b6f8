"""The names of the Python API (:mod:`tiltcli.api`) that ``tiltcli.<name>`` reaches: one
list for the package's lazy ``__getattr__`` and the API's ``__all__``."""

API_NAMES = (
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
)
