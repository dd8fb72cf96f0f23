"""series.csv: scalar time series of a stage, one row per output time (DESIGN.md §5).

A header line of column names, then one line per row, ``\\n``-terminated, comma-separated
(csv quoting for text). Floats are written as ``repr(float(x))`` (the shortest text that reads
back to the same double), integers as integers, booleans as ``True``/``False``, None as an empty
field, so the text of a row depends on its values only: a run resumed with
``SeriesWriter.resume`` writes the same bytes as an uninterrupted one. Read with
``pandas.read_csv`` (``nan``/``inf`` are understood).

Crash safety: a new file appears complete with its header (written under a temporary name, then
``os.replace``); rows are appended one ``write`` each and flushed, so a killed writer leaves
whole lines; ``resume`` rewrites the kept rows atomically.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from polysq_cli.io.durable import temporary_name

SERIES_NAME = "series.csv"


def format_value(v) -> str:
    """The CSV text of one value (see the module docstring)."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "True" if v else "False"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        if "\n" in v or "\r" in v:
            raise ValueError(f"series values must be one line, got {v!r}")
        return v
    if isinstance(v, np.ndarray) and v.ndim == 0:
        return format_value(v.item())
    raise TypeError(f"series values must be scalars, got {type(v).__name__}")


def _csv_line(fields: Iterable[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(list(fields))
    return buf.getvalue()


def _parse_line(line: str) -> list[str]:
    return next(csv.reader([line.rstrip("\n")]), [])


class SeriesWriter:
    """Writes ``columns`` to a new CSV file at ``path`` (replacing any file there).

    Rows are given as a dict (``append``, every column exactly once) or a list in column order
    (``append_row``); the file is flushed every ``flush_every`` rows (1: every row) and on
    ``flush``/``close``. Usable as a context manager.
    """

    def __init__(self, path, columns: Sequence[str], *, flush_every: int = 1):
        self._setup(path, columns, flush_every)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # The header is written under a temporary name that then replaces the file, so a
        # process killed here never leaves an empty series.csv behind.
        tmp = temporary_name(self.path)
        try:
            self._f = open(tmp, "w", encoding="utf-8", newline="")
            try:
                self._f.write(self._header)
                self._f.flush()
                os.replace(tmp, self.path)  # the open handle follows the file
            except BaseException:
                self._f.close()
                raise
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def _setup(self, path, columns, flush_every) -> None:
        self.path = Path(path)
        self.columns = [str(c) for c in columns]
        if len(set(self.columns)) != len(self.columns) or not self.columns:
            raise ValueError(f"series {self.path}: columns must be unique and not empty, "
                             f"got {self.columns}")
        self.flush_every = max(1, int(flush_every))
        self._header = _csv_line(self.columns)
        self._pending = 0

    @classmethod
    def resume(cls, path, columns: Sequence[str], up_to_time: float,
               time_column: str = "time_s", *, flush_every: int = 1) -> "SeriesWriter":
        """Keep the rows of ``path`` up to the first one with ``time_column`` > ``up_to_time``
        (the file is rewritten atomically, kept rows byte for byte) and continue appending.

        A missing or empty file starts afresh; an unterminated last line (a crash while
        writing) is dropped. ValueError naming the file when its header differs from
        ``columns`` or a kept row cannot be read.
        """
        self = cls.__new__(cls)
        self._setup(path, columns, flush_every)
        if time_column not in self.columns:
            raise ValueError(f"series {self.path}: no time column {time_column!r} in "
                             f"{self.columns}")
        path = self.path
        if not path.is_file() or path.stat().st_size == 0:
            return cls(path, columns, flush_every=flush_every)
        text = path.read_bytes().decode("utf-8")
        lines = text.splitlines(keepends=True)
        if not lines[0].endswith("\n") or _parse_line(lines[0]) != self.columns:
            raise ValueError(f"series {path} has columns {_parse_line(lines[0])}, this run "
                             f"writes {self.columns}")
        t_col = self.columns.index(time_column)
        kept = [lines[0]]
        limit = float(up_to_time)
        for number, line in enumerate(lines[1:], start=2):
            if not line.endswith("\n"):
                break  # an incomplete last line
            fields = _parse_line(line)
            try:
                if len(fields) != len(self.columns):
                    raise ValueError(f"{len(fields)} fields")
                t = float(fields[t_col])
            except ValueError as exc:
                raise ValueError(f"series {path} line {number} cannot be read: {exc}") from None
            if not t <= limit:  # also NaN
                break
            kept.append(line)
        tmp = temporary_name(path)
        try:
            with open(tmp, "w", encoding="utf-8", newline="") as f:
                f.write("".join(kept))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._f = open(path, "a", encoding="utf-8", newline="")
        return self

    def append(self, row: dict) -> None:
        """One row from a dict holding every column exactly once."""
        missing = [c for c in self.columns if c not in row]
        extra = [k for k in row if k not in self.columns]
        if missing or extra:
            raise ValueError(f"series {self.path}: row "
                             + (f"lacks {missing}" if missing else "")
                             + ("; " if missing and extra else "")
                             + (f"has unknown columns {extra}" if extra else ""))
        self._write([row[c] for c in self.columns])

    def append_row(self, values: Sequence) -> None:
        """One row from values in column order."""
        values = list(values)
        if len(values) != len(self.columns):
            raise ValueError(f"series {self.path}: row has {len(values)} values for "
                             f"{len(self.columns)} columns")
        self._write(values)

    def _write(self, values: list) -> None:
        self._f.write(_csv_line(format_value(v) for v in values))
        self._pending += 1
        if self._pending >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        self._f.flush()
        self._pending = 0

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()

    def __enter__(self) -> "SeriesWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
