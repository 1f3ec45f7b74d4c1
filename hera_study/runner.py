"""Running a design study: the designs executed as the Monte Carlo runs are, their records,
resume and results (numeric driver).

Execution is :mod:`hera_sym.campaigns.execution`'s (in process, a local process pool, or a
Dask cluster: ``scheduler="tcp://host:port"``, every worker with hera installed and the output
folder at the same path). Each finished design is appended to ``designs.jsonl`` in the output
folder and flushed; ``study.json`` holds the study's definition and fingerprint. A design whose
chain fails is recorded with its reason and never stops the study. ``resume=True`` runs only
the designs without a record (a line cut by a kill is dropped; a design's tables finished
before the kill are reused, see :mod:`hera_study.chain`). The results are always computed from
the records read back from the file, sorted by design index, so every design's figures and
gradients (and ``designs.csv``) are the same bit for bit however the designs were executed or
interrupted; the wall times and which design made a shared table set are not.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import math
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from threadpoolctl import threadpool_limits

from hera_study import chain as ch
from hera_study.definition import StudyError
from hera_study.optimizer import optimize_study
from hera_study.plots import FIGURE_FILES
from hera_study.results import SUMMARY_FILE, TABLE_FILE, study_results, write_results
from hera_sym.campaigns import records as record_files
from hera_sym.campaigns.definition import load_campaign
from hera_sym.campaigns.execution import default_workers, execute
from hera_sym.core import toml_files as tf
from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import raise_pending
from hera_sym.core.outputs import (
    check_output_folder,
    folder_lock,
    write_manifest,
    write_text_whole,
)
from hera_sym.model.data import dataset_fingerprint, json_safe
from hera_sym.model.plant import Aircraft
from hera_sym.optimize.missions import load_mission
from hera_sym.sim.scenarios import SCENARIO_DIR

_RUN_LOCK = threading.Lock()
RECORDS_FILE = "designs.jsonl"  # one JSON object per finished design, appended
STUDY_FILE = "study.json"  # the study's definition and fingerprint
TABLES_DIR = "tables"  # the designs' envelope and gain tables, one folder per table set
# every name a study writes into its folder: a folder holding anything else is refused
STUDY_OUTPUTS = (RECORDS_FILE, STUDY_FILE, TABLES_DIR, TABLE_FILE, SUMMARY_FILE,
                 *FIGURE_FILES)


@dataclass(frozen=True)
class StudyJob:
    """A study's designs as a job of :mod:`hera_sym.campaigns.execution`."""

    setup: ch.StudySetup
    preload = ("hera_study.chain",)
    key = "study"

    def prepare(self):
        ch.prepare(self.setup)

    def run(self, design):
        # one design at a time per process (a threaded Dask worker shares the simulators and
        # the optimizer's NLP between its threads), each on one BLAS thread (so the pool, Dask
        # and one process compute alike, and two designs do not oversubscribe the cores)
        with _RUN_LOCK, threadpool_limits(limits=1, user_api="blas"):
            return ch.evaluate(self.setup, design)


def record_problem(rec):
    """Why ``rec`` (a decoded ``designs.jsonl`` line) is not a well-formed design record, or
    None: an object with an integer ``index``, a ``design`` object, a ``figures`` object of
    numbers and nulls, and ``error`` text or null."""
    if not isinstance(rec, dict):
        return "not a JSON object"
    i = rec.get("index")
    if isinstance(i, bool) or not isinstance(i, int) or i < 0:
        return f"index {i!r} is not a design index"
    if not isinstance(rec.get("design"), dict):
        return "design is not an object"
    figs = rec.get("figures")
    if not isinstance(figs, dict) or not all(
            v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)
                          and math.isfinite(v)) for v in figs.values()):
        return "figures is not an object of numbers"
    err = rec.get("error")
    if err is not None and not isinstance(err, str):
        return "error is not text"
    return None


def _files_sha256(paths):
    """SHA-256 of the files ``paths`` (each name and its bytes, in order)."""
    h = hashlib.sha256()
    for p in paths:
        h.update(str(p).encode() + b"\0" + Path(p).read_bytes())
    return h.hexdigest()


def fingerprint(study, dataset):
    """Identity of a study's designs and figures (hex digest): the study's definition, every
    file of the dataset folder (the aircraft, its tables, its envelope and gain tables, its
    controller defaults), the mission, scenario and campaign the chain runs, the controller
    files named, and the code's version (the package's, its tables' and its evaluation's). A
    resume refuses records made with any of them different."""
    chain = study.chain
    ac_folder = Path(Aircraft.load(dataset).dataset.path)
    data_files = sorted(p for p in ac_folder.rglob("*") if p.is_file())
    controllers = sorted({chain["controller"], *(lv for v in study.variables
                                                 if not v.continuous for lv in v.levels)}
                         - {""})
    ident = {"study": study.definition(), "dataset": dataset_fingerprint(dataset),
             "dataset_files": _files_sha256(data_files),
             "mission": asdict(load_mission(chain["mission"])),
             "scenario": _files_sha256([tf.resolve(chain["scenario"], SCENARIO_DIR,
                                                   "scenario")]),
             "campaign": load_campaign(chain["campaign"]).definition(),
             "controllers": _files_sha256(controllers),
             "version": importlib.metadata.version("hera-sym"), "tables": ch.TABLES_VERSION,
             "evaluation": ch.EVALUATION_VERSION}
    return hashlib.sha256(json.dumps(json_safe(ident), sort_keys=True).encode()).hexdigest()


def study_setup(study, out, dataset=None):
    """The :class:`hera_study.chain.StudySetup` of ``study`` writing its tables under
    ``out``."""
    return ch.StudySetup(dataset=None if dataset is None else str(Path(dataset).resolve()),
                         tables_dir=str(Path(out).resolve() / TABLES_DIR),
                         chain=tuple(sorted(study.chain.items())),
                         fixed=tuple(sorted(study.fixed.items())),
                         variables=tuple(v.name for v in study.variables))


def run_study(study, out, workers=None, scheduler=None, resume=False, dataset=None,
              progress=None, optimize=False, plot=False):
    """Run (or resume) ``study`` into the folder ``out``; returns the results dict (the JSON
    of ``hera-sym study``, :func:`hera_study.results.study_results`).

    ``workers``: local processes (default: the cores; 1 in this process); ``scheduler``: a
    Dask address instead; ``progress``: optional callable ``progress(done, total)``;
    ``optimize``: also minimize the study's figure with the gradient-based optimizer and
    verify its optimum in closed loop (:mod:`hera_study.optimizer`); ``plot``: draw the
    figures into ``out`` (:mod:`hera_study.plots`).
    """
    t0 = time.perf_counter()
    out = Path(out)
    # the study's own folder: new, empty, or one its manifest says a study wrote (a user's
    # file there would be overwritten, the current folder filled)
    check_output_folder(out, ch.OWNER, f"--out {out}")
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out, "study", "--out"):  # two studies never mix their records
        write_manifest(out, ch.OWNER, STUDY_OUTPUTS)
        records, executed, dropped = _run_locked(study, out, workers, scheduler, resume,
                                                 dataset, progress)
        n_workers = None if scheduler else (workers or default_workers())

        def results(optimum):
            res = study_results(study, records, optimum)
            res["executed"], res["dropped_records"] = executed, dropped
            res["wall_time_s"] = time.perf_counter() - t0
            res["executor"] = "dask" if scheduler else (
                "local" if n_workers > 1 and executed > 1 else "in-process")
            res["workers"] = n_workers
            res["out"] = str(out)
            res["files"] = write_results(res, records, out, study, plot)
            return res

        res = results(None)  # the designs' results are written before any optimization
        if optimize:
            try:
                optimum = optimize_study(study, study_setup(study, out, dataset), records)
            except HeraError as err:  # the designs' results stay written; say why
                raise_pending()
                optimum = {"error": str(err).splitlines()[0]}
            res = results(optimum)
    return res


def _run_locked(study, out, workers, scheduler, resume, dataset, progress):
    """The designs of ``study`` recorded in ``out`` (locked): ``(records sorted by index,
    designs executed now, malformed lines dropped)``."""
    fp = fingerprint(study, dataset)
    try:
        existing, dropped = record_files.open_records(out, RECORDS_FILE, STUDY_FILE, fp,
                                                      resume, record_problem, "study")
    except record_files.RecordsError as err:
        raise StudyError(str(err)) from None
    meta = {"fingerprint": fp, "definition": study.definition(),
            "study_file": str(study.path) if study.path else None,
            "dataset": None if dataset is None else str(dataset)}
    write_text_whole(out / STUDY_FILE, json.dumps(json_safe(meta), indent=2) + "\n")
    n = len(study.designs)
    done = {r["index"] for r in existing}
    pending = [{"index": i, **d} for i, d in enumerate(study.designs) if i not in done]
    count = [len([i for i in done if i < n])]
    if progress:
        progress(count[0], n)
    job = StudyJob(study_setup(study, out, dataset))
    if pending:  # the results of the records so far go first: a run stopped before its end
        # leaves its records and no table, summary or figures of fewer designs (a campaign's)
        for name in (TABLE_FILE, SUMMARY_FILE, *FIGURE_FILES):
            (out / name).unlink(missing_ok=True)
    with record_files.RecordWriter(out / RECORDS_FILE) as writer:
        def on_record(rec):
            writer.append(rec)
            count[0] += 1
            if progress:
                progress(count[0], n)

        if pending:  # a resume with nothing left builds nothing
            execute(job, pending, on_record, workers=workers, scheduler=scheduler)
    records, _ = record_files.scan_records(out / RECORDS_FILE, record_problem)
    records = [r for r in records if r["index"] < n]
    if len(records) < n:
        raise StudyError(f"{n - len(records)} designs have no record in {out / RECORDS_FILE}; "
                         "rerun with --resume")
    return records, len(pending), dropped
