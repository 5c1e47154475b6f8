"""Loading a config for a command: the shipped aircraft, a TOML file or a ``Config``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, overload

if TYPE_CHECKING:
    from tiltcli.config.schema import Config, Scenario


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
    TypeError
        ``overrides`` given as one string instead of a list of them.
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

    if isinstance(overrides, str | bytes):  # list("a=1") would be one override per letter
        raise TypeError(
            f"overrides must be a list of 'dotted.key=value' strings, not one string "
            f"(got {overrides!r}: give [{overrides!r}])"
        )
    cfg, scn = load(None if path is None else Path(path), scenario, list(overrides))
    if scenario is None:
        return cfg
    assert scn is not None
    return Setup(cfg, scn)


def as_config(config: Any) -> Config:
    """The ``Config`` of ``config``: a ``Config``, a :class:`Setup`, a TOML path, or None
    (the shipped aircraft)."""
    if config is None or isinstance(config, str | Path):
        return load_config(config)
    return config.config if isinstance(config, Setup) else config


def config_and_scenario(config: Any, scenario: str) -> tuple[Config, Scenario]:
    """The config and scenario a command flies: a :class:`Setup`'s own, or ``config``
    (see :func:`as_config`) with the shipped ``scenario``."""
    if isinstance(config, Setup):
        return config.config, config.scenario
    return as_config(config), load_config(scenario=scenario).scenario
