"""Reading a saved .rrd back in the rerun tests: its chunks by entity path and columns."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path


def chunks_by_entity(path: Path) -> dict[str, list]:
    """Every chunk of the recording, by entity path (static and temporal)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for chunk in RrdReader(path).stream():
            out.setdefault(str(chunk.entity_path), []).append(chunk)
    return out


def column_values(chunks: list, needle: str, temporal_only: bool = False) -> list:
    """Every value of the first column whose name contains ``needle``, over the chunks
    (static chunks left out with ``temporal_only``)."""
    values: list = []
    for chunk in chunks:
        if temporal_only and chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if needle in name:
                values += batch.column(name).to_pylist()
                break
    return values


def iter_entity_rows(path: Path) -> Iterator[tuple[str, bool, int]]:
    """Yield (entity path, is_static, rows) for each chunk of an .rrd file."""
    from rerun.chunk import RrdReader

    for chunk in RrdReader(path).stream():
        yield str(chunk.entity_path), bool(chunk.is_static), int(chunk.num_rows)
