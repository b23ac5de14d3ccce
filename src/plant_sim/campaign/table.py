"""The campaign's table: one row per run, in Parquet (pyarrow), appended as runs finish.

Parquet files cannot grow, so the table is a folder of part files, each written whole to a
temporary name and renamed (a campaign killed at any instant leaves only complete parts); a
finished campaign compacts them into one. Reading takes every part, in name order.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pnmpc_core.errors import PnmpcError

TABLE_DIR = "runs"


class TableWriter:
    """Rows are buffered and written as a part every ``every_s`` seconds or ``every_rows`` rows."""

    def __init__(self, out: Path, *, every_s: float = 2.0, every_rows: int = 50) -> None:
        self.folder = out / TABLE_DIR
        self.folder.mkdir(parents=True, exist_ok=True)
        self.every_s = every_s
        self.every_rows = every_rows
        self._rows: list[dict[str, Any]] = []
        self._last = time.monotonic()
        self._next = 1 + max((int(p.stem.split("-")[1]) for p in self.folder.glob("part-*.parquet")), default=0)

    def add(self, row: dict[str, Any]) -> None:
        self._rows.append(row)
        if len(self._rows) >= self.every_rows or time.monotonic() - self._last >= self.every_s:
            self.flush()

    def flush(self) -> None:
        if self._rows:
            write_part(self.folder / f"part-{self._next:06d}.parquet", self._rows)
            self._next += 1
            self._rows = []
        self._last = time.monotonic()


def write_part(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    tmp = path.with_suffix(".tmp")
    pq.write_table(pa.Table.from_pylist(list(rows)), tmp)
    os.replace(tmp, path)


def read_table(out: Path) -> pa.Table | None:
    """Every row written so far (None if none), sorted by run_id."""
    parts = sorted((out / TABLE_DIR).glob("part-*.parquet"))
    if not parts:
        return None
    try:
        tables = [pq.read_table(p) for p in parts]
    except (OSError, pa.ArrowInvalid) as exc:
        raise PnmpcError(f"{out / TABLE_DIR}: a part of the table cannot be read: {exc}") from None
    table = pa.concat_tables(tables, promote_options="permissive")
    ids = table.column("run_id").to_pylist()
    last = {run: k for k, run in enumerate(ids)}  # a run twice (a compaction cut short): its latest row
    if len(last) != len(ids):
        table = table.take(sorted(last.values()))
    return table.sort_by("run_id")


def done_ids(out: Path) -> set[str]:
    table = read_table(out)
    return set() if table is None else set(table.column("run_id").to_pylist())


def compact(out: Path) -> Path:
    """One part holding every row (sorted by run_id) in place of many; returns its path."""
    folder = out / TABLE_DIR
    parts = sorted(folder.glob("part-*.parquet"))
    table = read_table(out)
    if table is None:
        raise PnmpcError(f"{folder}: no rows to compact")
    last = int(parts[-1].stem.split("-")[1])
    target = folder / f"part-{last + 1:06d}.parquet"
    tmp = target.with_suffix(".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, target)  # the rows are now twice in the folder, once in the new part...
    for p in parts:  # ...until the old parts go; a kill in between leaves duplicates, dropped on reading
        p.unlink()
    return target


def rows(table: pa.Table) -> list[dict[str, Any]]:
    return table.to_pylist()
