"""``export`` as a library: a run directory's tables in another form."""

from __future__ import annotations

from pathlib import Path


def export(run_dir: str | Path, to: str = "parquet") -> list[Path]:
    """Write a run directory's tables in another form, into it, as ``tiltcli export``:
    ``parquet`` (timeseries.parquet / runs.parquet, units in the schema), ``csv-per-run``
    (timeseries-000.csv ..., one per run for PlotJuggler) or ``mat`` (timeseries.mat,
    one struct per run, or runs.mat). Made from the CSV tiltcli wrote there: the same
    numbers to the bit. Returns the files written.

    Raises
    ------
    ValueError
        Not a tiltcli run directory, nothing to export, a file in the way that tiltcli
        did not write (nothing written), an unknown ``to`` or pyarrow missing (the
        CLI's messages).

    Examples
    --------
    >>> import tempfile, pandas as pd, tiltcli
    >>> folder = tiltcli.simulate("helicopter").save(tempfile.mkdtemp() + "/run")
    >>> [p.name for p in tiltcli.export(folder, "parquet")]
    ['timeseries.parquet']
    >>> pd.read_parquet(folder / "timeseries.parquet")["run"].unique().tolist()
    [0, 1]
    """
    from tiltcli.outputs.export import export_run_dir

    return export_run_dir(run_dir, to)
