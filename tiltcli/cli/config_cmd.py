"""``tiltcli config show | diff``: the resolved configuration, and what two differ in."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import ConfigOpt, SetOpt, UsageError, guarded

app = typer.Typer(
    help="The configuration a run flies: a config may name a base (extends = "
    '"kirst-wang-12t" or a path) and give only the keys it changes.',
    no_args_is_help=True,
)

ScenarioOpt = Annotated[
    str | None,
    typer.Option(
        "--scenario",
        metavar="NAME|FILE",
        help="Also resolve a scenario: transition, back-transition, helicopter, fixed-wing "
        "or a scenario TOML file (default: none, or the config's own [scenario]).",
    ),
]
FileArg = Annotated[
    Path,
    typer.Argument(
        help="A config TOML file, a run directory (its config.toml) or a shipped aircraft name."
    ),
]


InitArg = Annotated[Path, typer.Argument(help="The overlay file to write (must not exist).")]

OVERLAY = """\
# A tiltcli config overlay: the base below gives every key, this file only what differs.
# See the resolved result with `tiltcli config show --config {name}`, what it changes
# with `tiltcli config diff {base} {name}`, fly it with `--config {name}`.
extends = "{base}"

# [aircraft]
# mass_kg = 13000.0                # Table 1 gives 12000 kg
# [aircraft.wing]
# span_m = 27.0
# [control]
# rate_hz = 100.0
"""


@app.command("init")
@guarded
def init(path: InitArg) -> None:
    """Write a short commented overlay config that extends the shipped Kirst-Wang 12 t
    aircraft: uncomment and change only the keys that differ.

    Exit codes: 0 written, 2 bad input (the file exists, or its folder does not)."""
    from tiltcli.config.loader import DEFAULT_AIRCRAFT

    if path.exists() or path.is_symlink():
        raise UsageError(f"{path}: already exists (config init never overwrites a file)")
    if not path.parent.is_dir():
        raise UsageError(f"{path}: folder {path.parent} does not exist")
    text = OVERLAY.format(name=path.name, base=DEFAULT_AIRCRAFT.removesuffix(".toml"))
    try:
        with open(path, "x", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise UsageError(f"{path}: cannot write ({exc.strerror or exc})") from None
    typer.echo(str(path))


@app.command("show")
@guarded
def show(config: ConfigOpt = None, scenario: ScenarioOpt = None, set_: SetOpt = None) -> None:
    """Print the resolved configuration (its base layered under it, --set applied, every
    key; a run's own [simulate], [gust] or [sweep] settings as written) as TOML on stdout:
    what a run with the same options flies.

    Exit codes: 0 done, 2 bad input."""
    from tiltcli.config import load, to_toml

    cfg, scn = load(config, scenario or _embedded_scenario(config), list(set_ or []))
    typer.echo(to_toml(cfg, scn) + _run_settings(config), nl=False)


def _run_settings(path: Path | None) -> str:
    """The run's own settings tables of a config file ([simulate], [gust], [sweep]), as
    written, so that show prints what the file flies."""
    from tiltcli.config.loader import COMMAND_TABLES, read_config_file

    if path is None:
        return ""
    raw, _ = read_config_file(path)
    tables = [t for t in COMMAND_TABLES if isinstance(raw.get(t), dict)]
    return "".join("\n" + common.settings_toml(t, raw[t]) for t in tables)


@app.command("diff")
@guarded
def diff(a: FileArg, b: FileArg, format_: common.TableFormatOpt = common.TableFormat.table) -> None:
    """List the keys whose resolved values differ between config A and config B (their
    bases resolved; each [scenario] and the run's own settings tables, [simulate],
    [gust], [sweep], compared too), one 'key: A -> B' line each; -f json: {"a", "b",
    "differ": {key: {"a": value, "b": value}}} on stdout (a key absent from one side
    has no entry for it).

    Exit codes: 0 the two are the same, 1 they differ, 2 bad input."""
    left, right = _flat(a), _flat(b)
    keys = [
        k for k in sorted(set(left) | set(right)) if left.get(k, _MISSING) != right.get(k, _MISSING)
    ]
    if format_ is common.TableFormat.json:
        sides = (("a", left), ("b", right))
        differ = {k: {n: side[k] for n, side in sides if k in side} for k in keys}
        common.print_json({"a": str(a), "b": str(b), "differ": differ})
    else:
        for key in keys:
            typer.echo(
                f"{key}: {_show(left.get(key, _MISSING))} -> {_show(right.get(key, _MISSING))}"
            )
    if keys:
        typer.echo(f"{len(keys)} key(s) differ", err=True)
        raise typer.Exit(1)
    typer.echo("no key differs", err=True)


_MISSING = object()


def _show(value: Any) -> str:
    if value is _MISSING:
        return "(absent)"
    return common.shorten(value, 80)


def _embedded_scenario(path: Path | None) -> Path | None:
    """The config file itself when it holds a [scenario] (a run's config.toml)."""
    from tiltcli.config.loader import read_config_file

    if path is None:
        return None
    data, _ = read_config_file(path)
    return path if isinstance(data.get("scenario"), dict) else None


def _flat(path: Path) -> dict[str, Any]:
    """Dotted key -> value of a config file, resolved and validated."""
    from tiltcli.config import load
    from tiltcli.config.loader import COMMAND_TABLES, read_config_file, shipped_aircraft

    if path.is_dir() and (path / "config.toml").is_file():
        path = path / "config.toml"  # a run directory: the config it flew
    if not path.is_file() and str(path).removesuffix(".toml") in shipped_aircraft():
        cfg, scn = load(None)  # a shipped aircraft named as the base it is
    elif not path.is_file():
        raise UsageError(f"{path}: file not found")
    else:
        cfg, scn = load(path, _embedded_scenario(path))
    data: dict[str, Any] = cfg.model_dump(mode="json")
    if scn is not None:
        data["scenario"] = scn.model_dump(mode="json")
    if path.is_file():  # a run's own settings ([simulate], [gust], [sweep]) as written
        raw, _ = read_config_file(path)
        data.update({t: raw[t] for t in COMMAND_TABLES if isinstance(raw.get(t), dict)})
    from tiltcli.cli.tables import flat_rows

    return dict(flat_rows(data))
