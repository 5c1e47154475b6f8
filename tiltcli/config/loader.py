"""Load, override and validate configuration files.

Bad input never produces a traceback: every problem becomes a :class:`ConfigError`
holding one line per problem, naming the key and the offending value.
"""

from __future__ import annotations

import copy
import hashlib
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, overload

import tomli_w
from pydantic import BaseModel, ValidationError

from tiltcli.config.schema import Config, Scenario

DEFAULT_AIRCRAFT = "kirst-wang-12t.toml"
SCENARIOS = {
    "helicopter": "helicopter-step.toml",
    "fixed-wing": "fixed-wing-step.toml",
    "transition": "transition.toml",
    "back-transition": "back-transition.toml",
}


COMMAND_TABLES = ("gust", "simulate", "sweep")
"""Tables of a run directory's config.toml that hold the settings of the command that flew
it (``tiltcli gust``, ``simulate``, ``sweep``), not the aircraft: read by that command."""


class ConfigError(Exception):
    """Invalid configuration; ``lines`` holds one message per problem."""

    def __init__(self, lines: list[str]):
        super().__init__("\n".join(lines))
        self.lines = lines


def _data_file(kind: str, name: str) -> str:
    return resources.files("tiltcli").joinpath("data", kind, name).read_text(encoding="utf-8")


MAGNITUDE_LIMIT = 1e9
"""Largest magnitude of any number in a config or scenario: the shipped aircraft's largest
is its pitch inertia, 1.56e5 kg m2; past this the flight model overflows a float."""
MIN_SAMPLES = 10
"""Fewest control samples a run must hold to mean anything."""
MAX_SAMPLES = 2_000_000
"""Most control samples a run may hold (5.6 h at 100 Hz): the recorded table of one run
then takes about half a gigabyte."""
MAX_CORRIDOR_CELLS = 10_000_000
"""Largest corridor grid, corridor.speed_points x corridor.tilt_points."""
CHECKED_BY_RUN = frozenset({"scenario.duration_s"})
"""Keys :func:`check_run` judges (with the memory they would need) instead of the
magnitude limit."""
_BYTES_PER_SAMPLE = 8 * 40  # a recorded sample (about 30 columns) and its wind and refs
_BYTES_PER_CELL = 8 * 12  # the corridor's arrays per grid cell


def _short(value: object, limit: int = 60) -> str:
    """``repr`` of a value, cut to ``limit`` characters (a 50 MB value is not echoed)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 20]}... ({len(text)} characters)"


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def _read_toml(path: Path | None, kind: str, default: str) -> tuple[dict[str, Any], str]:
    if path is None:
        text, origin = _data_file(kind, default), f"<builtin {kind}/{default}>"
    else:
        origin = str(path)
        if not path.is_file():
            raise ConfigError([f"{path}: file not found"])
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise ConfigError([f"{path}: cannot read ({exc.strerror or exc})"]) from None
        if b"\0" in raw:
            raise ConfigError([f"{path}: a binary file, not TOML text"])
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(
                [f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"]
            ) from None
    return _parse_toml(text, origin), origin


def _parse_toml(text: str, origin: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError([f"{origin}: malformed TOML: {_short(str(exc), 200)}"]) from None
    except RecursionError:
        raise ConfigError([f"{origin}: malformed TOML: nested too deeply"]) from None


def _numbers(node: Any, prefix: str) -> list[tuple[str, float]]:
    """(dotted key, value) of every number in a parsed TOML tree."""
    if isinstance(node, dict):
        return [kv for k, v in node.items() for kv in _numbers(v, f"{prefix}{k}.")]
    if isinstance(node, list):
        return [kv for i, v in enumerate(node) for kv in _numbers(v, f"{prefix}{i}.")]
    if isinstance(node, int | float) and not isinstance(node, bool):
        return [(prefix.rstrip("."), node)]
    return []


def _check_magnitudes(data: dict[str, Any], prefix: str) -> list[str]:
    """One line per number past :data:`MAGNITUDE_LIMIT` (NaN and inf are the schema's)."""
    lines = []
    for key, value in _numbers(data, prefix):
        if key in CHECKED_BY_RUN or (isinstance(value, float) and not math.isfinite(value)):
            continue  # NaN and inf: the schema's own "finite number" line
        try:
            big = abs(value) > MAGNITUDE_LIMIT
        except OverflowError:
            big = True
        if big:
            lines.append(f"{key}: must lie within +-{MAGNITUDE_LIMIT:g} (got {_short(value, 40)})")
    return lines


def check_run(config: Config, scenario: Scenario) -> list[str]:
    """What makes a run meaningless or unaffordable: too few or too many control samples,
    a conversion or step that never starts within the run; one line each."""
    rate, duration = config.control.rate_hz, scenario.duration_s
    samples, substeps = duration * rate, config.control.plant_substeps
    if samples < MIN_SAMPLES:
        return [
            f"scenario.duration_s: {duration:g} s at control.rate_hz = {rate:g} Hz is "
            f"{int(samples)} control samples; a run needs at least {MIN_SAMPLES} "
            f"({MIN_SAMPLES / rate:g} s)"
        ]
    if samples > MAX_SAMPLES:
        return [
            f"scenario.duration_s: {duration:g} s at control.rate_hz = {rate:g} Hz is "
            f"{samples:.3g} control samples, which would need about "
            f"{_bytes(samples * _BYTES_PER_SAMPLE)} per run; at most {MAX_SAMPLES:g} "
            f"({MAX_SAMPLES / rate:g} s)"
        ]
    if samples * substeps > MAX_SAMPLES:  # the engine's work: RK4 steps of the plant
        return [
            f"scenario.duration_s x control.rate_hz x control.plant_substeps: {duration:g} s "
            f"x {rate:g} Hz x {substeps} is {samples * substeps:.3g} plant steps; at most "
            f"{MAX_SAMPLES:g} ({MAX_SAMPLES / rate / substeps:g} s at these rates)"
        ]
    lines = []
    if scenario.kind == "transition" and scenario.transition_start_s >= duration:
        lines.append(
            f"scenario.transition_start_s: the conversion starts at "
            f"{scenario.transition_start_s:g} s, not within the {duration:g} s run"
        )
    if scenario.kind == "step" and scenario.step_time_s >= duration:
        lines.append(
            f"scenario.step_time_s: the step comes at {scenario.step_time_s:g} s, "
            f"not within the {duration:g} s run"
        )
    return lines


MAX_RECORDED_BYTES = 4e9
"""Most memory the recorded tables of one engine call may take (a sweep records every
rate's run)."""


def check_recorded(config: Config, scenario: Scenario, runs: int, what: str) -> None:
    """Refuse ``runs`` recorded runs of ``scenario`` flown at once when their tables would
    not fit in :data:`MAX_RECORDED_BYTES`; ``what`` names the option that asks for them."""
    samples = scenario.duration_s * config.control.rate_hz + 1
    need = runs * samples * _BYTES_PER_SAMPLE
    if need > MAX_RECORDED_BYTES:
        fit = max(1, int(MAX_RECORDED_BYTES // (samples * _BYTES_PER_SAMPLE)))
        raise ConfigError(
            [
                f"{what}: {runs} recorded runs of {samples:.0f} samples would need about "
                f"{_bytes(need)}; at most {fit} fit in {_bytes(MAX_RECORDED_BYTES)} "
                "(or shorten scenario.duration_s)"
            ]
        )


def check_config(config: Config) -> list[str]:
    """What the schema allows but memory does not: the corridor grid."""
    c = config.corridor
    cells = c.speed_points * c.tilt_points
    if cells > MAX_CORRIDOR_CELLS:
        return [
            f"corridor.speed_points x corridor.tilt_points: {c.speed_points} x "
            f"{c.tilt_points} = {cells:.3g} grid cells would need about "
            f"{_bytes(cells * _BYTES_PER_CELL)}; at most {MAX_CORRIDOR_CELLS:g}"
        ]
    return []


MAX_EXTENDS_DEPTH = 8
"""Longest chain of ``extends`` a config may name."""


def shipped_aircraft() -> list[str]:
    """Names of the shipped aircraft a config may extend (``kirst-wang-12t``)."""
    folder = resources.files("tiltcli").joinpath("data", "aircraft")
    return sorted(
        f.name.removesuffix(".toml") for f in folder.iterdir() if f.name.endswith(".toml")
    )


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` layered on ``base``: tables merge key by key, any other value replaces."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _resolve_extends(
    data: dict[str, Any], origin: str, base_dir: Path | None, chain: tuple[str, ...] = ()
) -> dict[str, Any]:
    """A config with ``extends = "kirst-wang-12t"`` (a shipped aircraft) or ``extends =
    "path.toml"`` (relative to the file naming it) gives only the keys it changes: the
    base is read (its own ``extends`` too) and the config layered on it."""
    if "extends" not in data:
        return data
    data = dict(data)
    base = data.pop("extends")
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(
            [
                f"{origin}: extends must name a shipped aircraft ({', '.join(shipped_aircraft())}) "
                f"or a TOML file (got {_short(base)})"
            ]
        )
    if len(chain) >= MAX_EXTENDS_DEPTH:
        raise ConfigError([f"{origin}: extends chain longer than {MAX_EXTENDS_DEPTH} files"])
    name = base.removesuffix(".toml")
    if "/" not in base and name in shipped_aircraft():
        text, base_origin, next_dir = (
            _data_file("aircraft", f"{name}.toml"),
            f"<builtin aircraft/{name}.toml>",
            None,
        )
        parent = _parse_toml(text, base_origin)
    else:
        path = Path(base).expanduser()
        if not path.is_absolute():
            path = (base_dir or Path.cwd()) / path
        if not path.is_file():
            raise ConfigError(
                [
                    f"{origin}: extends {_short(base)}: no such file, and not a shipped aircraft "
                    f"({', '.join(shipped_aircraft())})"
                ]
            )
        parent, base_origin = _read_toml(path, "aircraft", "")
        base_origin = str(path.resolve())
        next_dir = path.parent
    if base_origin in chain or base_origin == origin:
        raise ConfigError([f"{origin}: extends {_short(base)} names itself (a cycle)"])
    parent = _resolve_extends(parent, base_origin, next_dir, (*chain, origin))
    return _merge(parent, data)


def read_config_file(path: Path | None) -> tuple[dict[str, Any], str]:
    """A config file as data with its ``extends`` resolved (the shipped aircraft when
    None), and its origin for messages."""
    data, origin = _read_toml(path, "aircraft", DEFAULT_AIRCRAFT)
    base_dir = path.parent if path is not None else None
    return _resolve_extends(data, origin, base_dir), origin


def _same_manoeuvre(embedded: Any, shipped: dict[str, Any]) -> bool:
    """Whether a config's own ``[scenario]`` flies what the shipped scenario does (kind,
    mode, direction): then it is the one flown (a run directory flown again)."""
    if not isinstance(embedded, dict):
        return False
    keys = (("kind", None), ("mode", None), ("direction", "forward"))
    return all(embedded.get(k, d) == shipped.get(k, d) for k, d in keys)


def parse_override(item: str) -> tuple[list[str], Any]:
    """Parse ``dotted.key=value``; the value is read as a TOML literal (never evaluated).

    A value that is not a TOML literal (``--set aircraft.name=Foo``) is taken as a string.
    """
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError([f"--set {_short(item)}: expected dotted.key=value"])
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    except RecursionError:
        raise ConfigError([f"--set {key}: value nested too deeply"]) from None
    return key.split("."), value


def _did_you_mean(key: str, known: Any) -> str:
    """``; did you mean 'x'?`` for the known key closest to ``key`` (nothing if none is)."""
    import difflib

    close = difflib.get_close_matches(key, [str(k) for k in known], n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _apply(
    data: dict[str, Any], path: list[str], value: Any, origin: str, prefix: str = ""
) -> None:
    """Set ``path`` (the key after ``prefix``, as the user wrote it) in ``data``."""
    node = data
    key = prefix + ".".join(path)
    for i, part in enumerate(path[:-1]):
        nxt = node.get(part)
        if not isinstance(nxt, dict):
            where = prefix + ".".join(path[: i + 1])
            hint = _did_you_mean(part, [k for k, v in node.items() if isinstance(v, dict)])
            raise ConfigError([f"--set {key}: {where} is not a table in {origin}{hint}"])
        node = nxt
    if path[-1] not in node:
        hint = _did_you_mean(path[-1], node)
        raise ConfigError(
            [f"--set {key}: unknown key (got {_short(value)}; not in {origin}){hint}"]
        )
    node[path[-1]] = value


def _fields_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """The field names of the sub-model at ``loc`` of ``model`` (empty when ``loc`` leads
    out of the models, into a table of free keys)."""
    for part in loc:
        field = model.model_fields.get(str(part))
        inner = None if field is None else field.annotation
        if not (isinstance(inner, type) and issubclass(inner, BaseModel)):
            return []
        model = inner
    return list(model.model_fields)


#: more keys missing than this is a partial file, said in one line
_MISSING_LISTED = 3


def _format_errors(
    exc: ValidationError, prefix: str, data: dict[str, Any], model: type[BaseModel]
) -> list[str]:
    lines, missing = [], []
    for err in exc.errors(include_url=False):
        loc = ".".join(str(p) for p in err["loc"])
        where = f"{prefix}{loc}" if loc else prefix.rstrip(".") or "config"
        msg, hint = err["msg"], ""
        if err["type"] == "missing":
            missing.append(where)
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
            hint = _did_you_mean(str(err["loc"][-1]), _fields_at(model, err["loc"][:-1]))
        got = err.get("input")
        shown = "" if isinstance(got, dict) else f" (got {_short(got)})"
        lines.append(f"{where}: {msg}{shown}{hint}")
    if len(missing) > _MISSING_LISTED:
        said = set(missing)
        lines = [line for line in lines if line.split(":", 1)[0] not in said]
        lines.append(
            f"{prefix.rstrip('.') or 'config'}: {len(missing)} required keys missing "
            f"({', '.join(missing[:_MISSING_LISTED])}, ...): a file must give every key "
            'unless it starts from another with `extends = "kirst-wang-12t"` (what '
            "`tiltcli config init` writes)"
        )
    return lines


def _validate(model: type[BaseModel], data: dict[str, Any], prefix: str) -> Any:
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_errors(exc, prefix, data, model)) from None


@overload
def load(
    config_path: Path | None, scenario: str | Path, overrides: list[str] | None = None
) -> tuple[Config, Scenario]: ...


@overload
def load(
    config_path: Path | None = None, *, scenario: str | Path, overrides: list[str] | None = None
) -> tuple[Config, Scenario]: ...


@overload
def load(
    config_path: Path | None = None,
    scenario: None = None,
    overrides: list[str] | None = None,
) -> tuple[Config, Scenario | None]: ...


def load(
    config_path: Path | None = None,
    scenario: str | Path | None = None,
    overrides: list[str] | None = None,
) -> tuple[Config, Scenario | None]:
    """Load the aircraft config and (optionally) a scenario, apply ``--set`` overrides.

    Parameters
    ----------
    config_path : aircraft TOML file; the shipped Kirst-Wang aircraft when None.
    scenario : a shipped scenario name (``transition``) or a TOML file path.
    overrides : ``dotted.key=value`` strings; keys starting ``scenario.`` go to the scenario.
    """
    cfg_data, cfg_origin = read_config_file(config_path)
    embedded = cfg_data.pop("scenario", None)  # a run directory's config.toml holds its own
    for table in COMMAND_TABLES:  # a run's own settings: read by its command (cli/common.py)
        cfg_data.pop(table, None)
    scn_data: dict[str, Any] | None = None
    scn_origin = ""
    if scenario is not None:
        if isinstance(scenario, str) and scenario in SCENARIOS:
            scn_data, scn_origin = _read_toml(None, "scenarios", SCENARIOS[scenario])
            scn_data = scn_data.get("scenario", scn_data)
            if _same_manoeuvre(embedded, scn_data):
                scn_data, scn_origin = copy.deepcopy(embedded), f"{cfg_origin} [scenario]"
        else:
            if not Path(scenario).exists():
                raise ConfigError(
                    [
                        f"--scenario {_short(str(scenario), 200)}: no such file, and not a shipped "
                        f"scenario ({', '.join(SCENARIOS)})"
                    ]
                )
            scn_data, scn_origin = _read_toml(Path(scenario), "scenarios", "")
        scn_data = scn_data.get("scenario", scn_data)
    errors: list[str] = []
    for item in overrides or []:
        try:
            path, value = parse_override(item)
            if path[0] == "scenario":
                if scn_data is None:
                    raise ConfigError([f"--set {item!r}: this command has no scenario"])
                _apply(scn_data, path[1:], value, scn_origin, "scenario.")
            else:
                _apply(cfg_data, path, value, cfg_origin)
        except ConfigError as exc:
            errors.extend(exc.lines)
    # validate everything that was applied, so one run reports every problem at once
    huge = _check_magnitudes(cfg_data, "")
    if scn_data is not None:
        huge += _check_magnitudes(scn_data, "scenario.")
    errors += huge
    said = tuple(line.split(":", 1)[0] + ":" for line in huge)  # one line per key
    config = scn = None
    try:
        config = _validate(Config, cfg_data, "")
    except ConfigError as exc:
        errors.extend(line for line in exc.lines if not line.startswith(said))
    if scn_data is not None:
        try:
            scn = _validate(Scenario, scn_data, "scenario.")
        except ConfigError as exc:
            errors.extend(line for line in exc.lines if not line.startswith(said))
    if config is not None and not errors:
        errors += check_config(config)
    if config is not None and scn is not None and not errors:
        errors += check_run(config, scn)
    if errors:
        raise ConfigError(errors)
    assert config is not None
    return config, scn


def to_toml(config: Config, scenario: Scenario | None = None) -> str:
    """The fully resolved configuration as TOML text (what a run directory stores)."""
    data = config.model_dump(mode="json")
    if scenario is not None:
        data["scenario"] = scenario.model_dump(mode="json")
    return tomli_w.dumps(data) + derived_comment(config)


def derived_comment(config: Config) -> str:
    """The limits derived from the keys (not keys themselves), as TOML comment lines:
    what each thrust and power limit comes from (the engines, fixed when sized)."""
    lines = [
        "# Derived, not keys: the limits the time simulations fly "
        f"(model.power_limit = {config.model.power_limit!r})",
        *(f"#   {line}" for line in config.aircraft.derived_limits()),
    ]
    return "\n" + "\n".join(lines) + "\n"


def config_hash(config: Config, scenario: Scenario | None = None) -> str:
    """SHA-256 of the resolved configuration, short form (12 hex digits)."""
    return hashlib.sha256(to_toml(config, scenario).encode()).hexdigest()[:12]


def with_updates(config: Config, updates: dict[str, Any]) -> Config:
    """A validated copy of ``config`` with dotted-key updates applied."""
    data = copy.deepcopy(config.model_dump(mode="json"))
    for key, value in updates.items():
        _apply(data, key.split("."), value, "config")
    return _validate(Config, data, "")
