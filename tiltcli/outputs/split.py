"""Series splitting: one mapping of 1-D columns per batch run.

A time series comes either as the CSV layout (1-D columns with an integer ``run``
column) or as the engine layout ((n_runs, n_samples) batch arrays); every reader of
runs (report, rerun sink) goes through :func:`split_runs`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

Columns = Mapping[str, np.ndarray]
"""A run's table: column name -> 1-D array."""


def split_runs(
    columns: Mapping[str, np.ndarray],
) -> list[tuple[int, dict[str, np.ndarray]]]:
    """Split contract columns into one mapping per batch run.

    Parameters
    ----------
    columns
        Either 1-D columns of equal length with an integer ``run`` column (the CSV
        layout; without ``run`` everything is run 0), or batch arrays of shape
        (n_runs, n_samples) (the engine layout; 1-D columns such as a shared
        ``time_s`` are broadcast to every run).

    Returns
    -------
    list of (run index, columns)
        Runs in order of first appearance, each column 1-D.

    Raises
    ------
    ValueError
        On mismatched lengths or a missing ``time_s`` column.
    """
    if "time_s" not in columns:
        raise ValueError("time series has no time_s column")
    arrays = {k: np.asarray(v) for k, v in columns.items()}
    batch = [a for a in arrays.values() if a.ndim == 2]
    if batch:
        shape = batch[0].shape
        for name, a in arrays.items():
            if name != "run" and a.shape not in (shape, shape[1:]):
                expected = shape if a.ndim == 2 else f"({shape[1]},) or {shape}"
                raise ValueError(f"column {name} has shape {a.shape}, expected {expected}")
        return [
            (r, {k: a[r] if a.ndim == 2 else a for k, a in arrays.items() if k != "run"})
            for r in range(shape[0])
        ]
    n = arrays["time_s"].shape[0]
    for name, a in arrays.items():
        if a.ndim != 1 or a.shape[0] != n:
            raise ValueError(f"column {name} has shape {a.shape}, expected ({n},)")
    if "run" not in arrays:
        return [(0, dict(arrays))]
    run = arrays["run"].astype(np.int64)
    _, first = np.unique(run, return_index=True)
    order = run[np.sort(first)]
    return [(int(r), {k: a[run == r] for k, a in arrays.items() if k != "run"}) for r in order]


def every_kth(n: int, step: int) -> np.ndarray:
    """Indices 0, ``step``, 2 ``step``, ... of ``n`` samples, the last sample always kept
    (int64; empty for no sample)."""
    idx = np.arange(0, n, step, dtype=np.int64)
    return np.append(idx, n - 1) if n and idx[-1] != n - 1 else idx
