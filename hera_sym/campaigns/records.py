"""Append-only record files of independent tasks, and their resume (numeric driver; the Monte
Carlo campaigns and the design studies keep their records so).

A record file holds one JSON object per finished task, appended and flushed as the task ends
(:class:`RecordWriter`); a line cut by a kill is neither kept nor counted. Beside it a
definition file (written whole) holds the fingerprint of what produced the records: a resume
(:func:`open_records`) continues the records only when the fingerprint is the same, and runs
only the indices that have no well-formed record. Whatever is computed from the records is
computed from the file read back and sorted by index, so it is the same bit for bit however
the tasks were executed or interrupted.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from hera_sym.core.errors import HeraError


class RecordsError(HeraError):
    """The records of a folder cannot be used (another definition, no definition file)."""


def scan_records(path, problem):
    """``(records, dropped)``: the records of a JSON-lines file for which ``problem(rec)`` is
    None, sorted by ``index`` (the first of an index wins), and how many complete lines were
    not such a record. The piece after the last newline, a line cut by a kill, is neither. A
    dropped record's task has no record: a resume runs it again. ([], 0) when the file does
    not exist."""
    path = Path(path)
    if not path.is_file():
        return [], 0
    data = path.read_bytes()
    seen, dropped = {}, 0
    for line in data.split(b"\n")[:-1]:  # the piece after the last newline is incomplete
        try:
            rec = json.loads(line)
        except ValueError:
            rec = None
        if problem(rec) is None:
            seen.setdefault(rec["index"], rec)
        elif line.strip():
            dropped += 1
    return [seen[i] for i in sorted(seen)], dropped


class RecordWriter:
    """Append-only JSON-lines writer: one line per record, flushed at once. A line cut by a
    kill is removed when the file is opened again."""

    def __init__(self, path):
        self.path = Path(path)
        if self.path.is_file():
            data = self.path.read_bytes()
            if data and not data.endswith(b"\n"):
                os.truncate(self.path, data.rfind(b"\n") + 1)
        self._fh = self.path.open("a", encoding="utf-8")

    def append(self, record):
        self._fh.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")
        self._fh.flush()

    def close(self):
        if not self._fh.closed:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_records(out, records_file, definition_file, fingerprint, resume, problem, what):
    """Check that the folder ``out`` may take the records of the work identified by
    ``fingerprint`` and return ``(records, dropped)`` already there (:func:`scan_records`).

    Without ``resume`` the folder must hold no records yet; with it, ``definition_file`` must
    hold the same fingerprint (``what``, e.g. "campaign", names the work in the messages).
    The caller then writes its definition file (with the fingerprint) whole.
    """
    out = Path(out)
    rec_path, meta_path = out / records_file, out / definition_file
    existing, dropped = scan_records(rec_path, problem)
    if not resume and (existing or (rec_path.is_file() and rec_path.stat().st_size)):
        raise RecordsError(f"{out} already holds the records of a {what}; pass --resume to "
                           "continue it or choose another --out")
    if resume and meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text())
        except (ValueError, UnicodeDecodeError):
            old = None
        if not isinstance(old, dict) or not isinstance(old.get("fingerprint"), str):
            raise RecordsError(f"{meta_path}: not a {what} file (a JSON object with the "
                               f"{what}'s fingerprint): cannot check that the records belong "
                               f"to this {what}; choose another --out")
        if old.get("fingerprint") != fingerprint:
            raise RecordsError(f"{meta_path}: the records were made by another {what} "
                               "definition (seed, ranges, controller or dataset differ); "
                               "choose another --out")
    elif resume and existing:
        raise RecordsError(f"{out}: records without {definition_file}; cannot check they "
                           f"belong to this {what}")
    return existing, dropped
