"""A study's rows on disk: one Parquet file per batch of finished trials in ``rows/``, one row
per trial, so that an interrupted study resumes with the trials it has not stored.

A batch is written to a temporary name and renamed into place, so a part is either whole or
absent; a trial whose row was not written yet when the process died is run again, and a row is
never stored twice (the keys already stored are skipped when the study starts). When a run
ends, its parts are merged into one (:meth:`RowStore.compact`), so a study directory kept
under version control gains one file per run, not one per batch.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

#: Columns that may be None in every row of a batch, and the type they have when not: a batch
#: of successes has no failure text, yet every part must give the column one type.
NULLABLE = {"failure": pa.string(), "min_separation_m": pa.float64()}


def _typed(table: pa.Table) -> pa.Table:
    for name, kind in NULLABLE.items():
        i = table.schema.get_field_index(name)
        if i >= 0 and pa.types.is_null(table.schema.field(i).type):
            table = table.set_column(i, name, table.column(i).cast(kind))
    return table


class RowStore:
    """The rows of one study directory."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.rows_dir = directory / "rows"
        self.rows_dir.mkdir(parents=True, exist_ok=True)

    def parts(self) -> list[Path]:
        return sorted(self.rows_dir.glob("part-*.parquet"))

    def read(self) -> pa.Table | None:
        """Every stored row, or None when there is none."""
        tables = [pq.read_table(p) for p in self.parts()]
        if not tables:
            return None
        return pa.concat_tables(tables, promote_options="default")

    def keys(self) -> set[str]:
        """The keys of the trials already stored."""
        keys: set[str] = set()
        for p in self.parts():
            keys.update(pq.read_table(p, columns=["key"]).column("key").to_pylist())
        return keys

    def append(self, rows: Sequence[dict[str, Any]]) -> Path | None:
        """Store ``rows`` as one new part; returns its path (None for no rows)."""
        if not rows:
            return None
        parts = self.parts()
        number = int(parts[-1].stem.split("-")[1]) + 1 if parts else 0
        path = self.rows_dir / f"part-{number:06d}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(_typed(pa.Table.from_pylist(list(rows))), tmp)
        os.replace(tmp, path)
        return path

    def compact(self) -> Path | None:
        """Merge every part into one new part, one row per key (the first stored), then remove
        the old parts; returns the merged part (None when there was nothing to merge). Dying
        part-way leaves the old parts, or the merged one beside some of them: readers keep one
        row per key, so either way nothing is lost or counted twice."""
        parts = self.parts()
        if len(parts) < 2:
            return None
        table = self.read()
        assert table is not None
        seen: set[str] = set()
        keep = []
        for i, key in enumerate(table.column("key").to_pylist()):
            if key not in seen:
                seen.add(key)
                keep.append(i)
        merged = self.append(table.take(keep).to_pylist())
        for p in parts:
            p.unlink()
        return merged
