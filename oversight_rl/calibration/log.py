"""The incident-log format (docs/calibration.md): per observed stream its horizon, its
incidents (time, type S or A, the mark where known) and its supervision record (the regime and
the Human effort, piecewise constant).

One CSV file, one row per record, the columns ``stream,record,time,type,mark,regime,effort``:

* ``supervision``: from ``time`` on, the regime (``human`` or ``ai``) and, under the Human, the
  effort in [0, 1] (empty under the AI, whose effort is the model's ``ai_effort``); each stream
  opens with one at time 0;
* ``incident``: an incident of ``type`` S (state) or A (action) at ``time``, its ``mark`` if
  known (else empty);
* ``end``: the stream's horizon ``T`` (its last row).

A stream's rows are contiguous and sorted by time. :func:`read_log` refuses a bad line with a
:class:`LogFormatError` that names the row (the file's line number) and the column.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oversight_rl.common.checks import short_repr
from oversight_rl.physics.regimes import AI, HUMAN

COLUMNS = ("stream", "record", "time", "type", "mark", "regime", "effort")
RECORDS = ("supervision", "incident", "end")
TYPES = {"S": 0, "A": 1}  # the order of physics.CHANNELS
REGIMES = {"human": HUMAN, "ai": AI}


class LogFormatError(ValueError):
    """A bad line of an incident log (the message names the file, the row and the column)."""


@dataclass(frozen=True)
class Stream:
    """One observed stream (a project, an episode).

    Attributes:
        name: the stream's label.
        horizon: the end ``T`` of the observation window ``[0, T]``.
        times: the incident times, sorted ``[n]``.
        types: 0 (S) or 1 (A) per incident.
        marks: the marks, NaN where unknown.
        starts: the start of each supervision piece (the first is 0), sorted.
        regimes: HUMAN (0) or AI (1) per piece.
        efforts: the Human effort per piece, NaN under the AI.
    """

    name: str
    horizon: float
    times: np.ndarray
    types: np.ndarray
    marks: np.ndarray
    starts: np.ndarray
    regimes: np.ndarray
    efforts: np.ndarray

    def effective_effort(self, ai_effort: float) -> np.ndarray:
        """``e_bar`` on each piece: the effort under the Human, ``ai_effort`` under the AI."""
        return np.where(self.regimes == HUMAN, self.efforts, ai_effort)


@dataclass(frozen=True)
class IncidentLog:
    """The streams of a log."""

    streams: tuple[Stream, ...]

    def counts(self) -> np.ndarray:
        """Incidents of each type over all streams ``[2]``."""
        return sum((np.bincount(s.types, minlength=2) for s in self.streams), np.zeros(2, int))

    def observed_time(self) -> float:
        """The sum of the horizons."""
        return float(sum(s.horizon for s in self.streams))

    def rescaled(self, unit: float) -> IncidentLog:
        """The log with its times and horizons in a unit ``unit`` times longer than its own
        (``unit`` of the model's time per unit of the log's)."""
        if unit == 1.0:
            return self
        return IncidentLog(tuple(dataclasses.replace(
            s, horizon=s.horizon * unit, times=s.times * unit, starts=s.starts * unit)
            for s in self.streams))

    def describe(self) -> str:
        n_s, n_a = self.counts()
        return (f"{len(self.streams)} streams, {self.observed_time():g} time units, "
                f"{n_s} state and {n_a} action incidents")


def read_log(path: str | Path) -> IncidentLog:
    """Read and check an incident log (the module docstring gives the format).

    Raises:
        LogFormatError: for the first bad line, naming its row and column; for a folder, or a
            file that is not UTF-8 text (binary, compressed, UTF-16, Latin-1).
        FileNotFoundError: if there is no such file.
        TypeError: if ``path`` is not a file name.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path={short_repr(path)} ({type(path).__name__}) is not a file name; "
                        "allowed: the file name of an incident log (str or Path)")
    path = Path(path)
    if path.is_dir():
        raise LogFormatError(f"{path} is a folder; allowed: an incident log file (CSV)")
    with path.open(newline="", encoding="utf-8-sig") as handle:  # a spreadsheet's BOM skipped
        rows = csv.reader(handle)
        try:
            return _read(path, rows)
        except UnicodeDecodeError as err:
            raise LogFormatError(f"{path}: not UTF-8 text (byte {err.object[err.start]:#04x}); "
                                 "allowed: a CSV log in UTF-8 (not binary, compressed, UTF-16 "
                                 "or Latin-1)") from None
        except csv.Error as err:
            raise LogFormatError(f"{path} row {rows.line_num}: {err}") from None


def _read(path: Path, rows) -> IncidentLog:
    """The log of the CSV ``rows`` of ``path`` (:func:`read_log`)."""
    header = next(rows, None)
    if header is None:
        raise LogFormatError(f"{path}: empty file; expected the header {','.join(COLUMNS)}")
    header = [h.strip() for h in header]
    if sorted(header) != sorted(COLUMNS):
        wrong = sorted(set(header) - set(COLUMNS)) or sorted(set(COLUMNS) - set(header))
        raise LogFormatError(f"{path} row 1: the header {','.join(header)} is not the "
                             f"log's (column {wrong[0] if wrong else '?'}); expected the "
                             f"columns {','.join(COLUMNS)} (any order)")
    reader = _Reader(path)
    for number, fields in enumerate(rows, start=2):
        if not any(f.strip() for f in fields):
            continue  # blank line
        if len(fields) != len(header):
            raise LogFormatError(f"{path} row {number}: {len(fields)} fields, the header "
                                 f"has {len(header)}")
        reader.add(number, {h: f.strip() for h, f in zip(header, fields)})
    return reader.finish()


class _Reader:
    """Gathers the rows of one stream at a time and checks each row as it comes."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.streams: list[Stream] = []
        self.seen: dict[str, int] = {}  # stream -> its first row
        self.current: dict | None = None

    def fail(self, number: int, column: str, problem: str) -> None:
        raise LogFormatError(f"{self.path} row {number}, column {column}: {problem}")

    def add(self, number: int, row: dict[str, str]) -> None:
        name = row["stream"]
        if not name:
            self.fail(number, "stream", "empty; allowed: any label of the stream")
        cur = self.current
        if cur is None or cur["name"] != name:
            if name in self.seen:
                self.fail(number, "stream", f"stream {name!r} appeared before (from row "
                          f"{self.seen[name]}): a stream's rows must be contiguous")
            self._close(number)
            self.seen[name] = number
            cur = self.current = {"name": name, "rows": [], "pieces": [], "end": None}
        record = row["record"]
        if record not in RECORDS:
            self.fail(number, "record", f"{record!r} is unknown; allowed: {', '.join(RECORDS)}")
        time = self._number(number, "time", row["time"])
        if time < 0:
            self.fail(number, "time", f"{time!r} is outside the horizon of stream {name!r}: "
                      "times start at 0")
        if cur["end"] is not None:
            end_row, horizon = cur["end"]
            where = (f"{time!r} is outside the horizon [0, {horizon!r}] of stream {name!r}"
                     if time > horizon else "a row after the stream's end")
            self.fail(number, "time", f"{where} (its end row is row {end_row})")
        last = cur["rows"][-1][1] if cur["rows"] else None
        if last is not None and time < last:
            self.fail(number, "time", f"{time!r} is before the previous row's time {last!r}: "
                      "a stream's rows must be sorted by time")
        if not cur["pieces"] and record != "supervision":
            self.fail(number, "record", f"stream {name!r} must open with a supervision row at "
                      "time 0 (the record covers the whole horizon)")
        if not cur["pieces"] and time != 0:
            self.fail(number, "time", f"{time!r}: stream {name!r}'s first supervision row "
                      "must be at time 0")
        getattr(self, f"_{record}")(number, row, time, cur)
        cur["rows"].append((number, time))

    def _supervision(self, number: int, row: dict, time: float, cur: dict) -> None:
        self._empty(number, row, ("type", "mark"), "supervision")
        regime = row["regime"]
        if regime not in REGIMES:
            self.fail(number, "regime", f"{regime!r} is unknown; allowed: human, ai")
        if REGIMES[regime] == AI:
            if row["effort"]:
                self.fail(number, "effort", "must be empty under the AI (its effort is the "
                          "model's ai_effort, env.params.ai_effort)")
            effort = math.nan
        else:
            effort = self._number(number, "effort", row["effort"])
            if not 0.0 <= effort <= 1.0:
                self.fail(number, "effort", f"{effort!r} is out of range; allowed: [0, 1]")
        cur["pieces"].append((time, REGIMES[regime], effort))

    def _incident(self, number: int, row: dict, time: float, cur: dict) -> None:
        self._empty(number, row, ("regime", "effort"), "incident")
        kind = row["type"]
        if kind not in TYPES:
            self.fail(number, "type", f"{kind!r} is unknown; allowed: S, A")
        mark = self._number(number, "mark", row["mark"]) if row["mark"] else math.nan
        cur.setdefault("incidents", []).append((time, TYPES[kind], mark))

    def _end(self, number: int, row: dict, time: float, cur: dict) -> None:
        self._empty(number, row, ("type", "mark", "regime", "effort"), "end")
        if time <= 0:
            self.fail(number, "time", f"{time!r}: the horizon must be positive")
        cur["end"] = (number, time)

    def _empty(self, number: int, row: dict, columns: tuple[str, ...], record: str) -> None:
        for column in columns:
            if row[column]:
                self.fail(number, column, f"must be empty in a {record} row, got {row[column]!r}")

    def _number(self, number: int, column: str, text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            self.fail(number, column, f"{text!r} is not a finite number")
        return value

    def _close(self, number: int | None) -> None:
        cur = self.current
        if cur is None:
            return
        if cur["end"] is None:
            where = f"row {number}" if number is not None else "the end of the file"
            raise LogFormatError(f"{self.path} {where}: stream {cur['name']!r} (from row "
                                 f"{self.seen[cur['name']]}) has no end row (its horizon)")
        incidents = np.array(cur.get("incidents", []), dtype=float).reshape(-1, 3)
        pieces = np.array(cur["pieces"], dtype=float).reshape(-1, 3)
        self.streams.append(Stream(
            name=cur["name"], horizon=cur["end"][1], times=incidents[:, 0],
            types=incidents[:, 1].astype(int), marks=incidents[:, 2], starts=pieces[:, 0],
            regimes=pieces[:, 1].astype(int), efforts=pieces[:, 2]))

    def finish(self) -> IncidentLog:
        self._close(None)
        if not self.streams:
            raise LogFormatError(f"{self.path}: no streams (only the header)")
        return IncidentLog(tuple(self.streams))


def write_log(path: str | Path, log: IncidentLog) -> Path:
    """Write ``log`` in the format :func:`read_log` reads (floats exactly, by ``repr``)."""
    if not isinstance(log, IncidentLog):
        raise TypeError(f"log={short_repr(log)} ({type(log).__name__}) is not an IncidentLog; "
                        "allowed: the log read_log or simulate_log returns")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    types = {v: k for k, v in TYPES.items()}
    regimes = {v: k for k, v in REGIMES.items()}
    with path.open("w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(COLUMNS)
        for s in log.streams:
            rows = [(t, 0, [s.name, "supervision", repr(float(t)), "", "", regimes[int(g)],
                            "" if g == AI else repr(float(e))])
                    for t, g, e in zip(s.starts, s.regimes, s.efforts)]
            rows += [(t, 1, [s.name, "incident", repr(float(t)), types[int(k)],
                             "" if math.isnan(m) else repr(float(m)), "", ""])
                     for t, k, m in zip(s.times, s.types, s.marks)]
            rows.sort(key=lambda r: (r[0], r[1]))  # a piece starting at t before t's incidents
            out.writerows(r[2] for r in rows)
            out.writerow([s.name, "end", repr(float(s.horizon)), "", "", "", ""])
    return path
