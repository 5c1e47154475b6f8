"""Outputs: run directories, matplotlib figures, the self-contained HTML report, the rerun sink.

Everything here works from the *run directory contract* (``run.json``, ``config.toml``,
``timeseries.csv``, ``metrics.json`` and, per command, figures, tables and recordings) or,
for the rerun sink, from the same columns held in memory. Column names, units and rerun
paths come from the one table of columns, :mod:`tiltcli.sim.columns`.

matplotlib, jinja2 and rerun are imported lazily inside the functions that need them, so
importing this package (and running ``tiltcli --help``) stays cheap.

Modules (each imports only those above it in this list)
-------------------------------------------------------
formats
    Text of the files: JSON, the time-series CSV (one ``%`` format per row), row tables.
split
    :func:`split_runs`: one mapping of 1-D columns per batch run.
rundir
    :class:`RunDir` (the one writer: private partial folder, publish or remove) and
    :func:`read_run_dir` / :func:`read_timeseries` / :func:`read_rows` (the one reader).
geometry
    The aircraft side view, its geometry read from the run's resolved config.
plots
    Report figures (matplotlib object API) rendered to inline SVG or PNG.
mpl
    The one figure helper (Agg canvas, rc, salt) and the one save.
corridor_plot, sweep_plot, campaign_plot, poles_plot, fault_plot, optimize_plot
    The figures the corridor, sweep, gust-campaign, tune-check, fault and optimize
    commands write.
report
    :func:`build_report`: the HTML report of one run directory or a comparison.
rerun_views
    The numbers the rerun views are drawn from (pure numpy): panel ranges, legend corners,
    deviation and estimate-error series, the live corridor, the flight path, the pitch
    factor of the side view, fault events.
rerun_entities
    What a recording holds: each run's entities (under a prefix) and the blueprints.
rerun_sink
    :func:`log_run`, :func:`log_tables`, :func:`log_run_dir` (one recording per run) and
    :func:`log_comparison` (several runs in one recording) to a rerun sink.
rerun_runs
    A gust campaign's worst runs against its median run, a sweep's rates, in one recording.
"""

from __future__ import annotations
