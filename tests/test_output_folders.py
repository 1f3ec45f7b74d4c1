"""Output folders: a command replaces only its own earlier output, never a user's folder, and a
name from a data file never becomes a path outside the output root."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from hera_sym.cli.main import main
from hera_sym.core import interrupts
from hera_sym.core.errors import DataError
from hera_sym.core.outputs import (
    MANIFEST,
    OutputError,
    check_output_folder,
    read_manifest,
    remove_stale_temporaries,
    staged_file,
    staged_files,
    staged_folder,
)


def _one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_sim_into_the_current_folder_is_refused_and_deletes_nothing(tmp_path, monkeypatch,
                                                                    capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "precious.txt").write_text("mine")
    assert main(["sim", "decoupling-speed", "--out", "."]) == 2
    assert "--out ." in _one_line(capsys)
    assert (tmp_path / "precious.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious.txt"]


def test_sim_refuses_a_folder_with_files_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["sim", "decoupling-speed", "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert f"--out {out}" in line and "notes.txt" in line
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_sim_replaces_its_own_output_whole(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sim", "decoupling-speed", "--out", str(out), "--plot", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)["files"]
    assert any(f.endswith(".png") for f in first)
    assert read_manifest(out) == ("hera-sym sim", {p.name for p in out.iterdir()} - {MANIFEST})
    assert main(["sim", "decoupling-speed", "--out", str(out), "--json"]) == 0
    second = json.loads(capsys.readouterr().out)["files"]
    assert sorted(p.name for p in out.iterdir() if p.name != MANIFEST) == \
        sorted(f.rsplit("/", 1)[1] for f in second) == ["summary.json", "timeseries.csv"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary left beside it


def test_one_command_does_not_replace_another_commands_output(tmp_path, capsys):
    out = tmp_path / "gains"
    out.mkdir()
    (out / "K_thetaP.csv").write_text("x")
    (out / MANIFEST).write_text(json.dumps({"written_by": "hera-sym gains",
                                            "files": ["K_thetaP.csv"]}))
    assert main(["sim", "decoupling-speed", "--out", str(out)]) == 2
    assert "hera-sym gains" in _one_line(capsys)
    assert (out / "K_thetaP.csv").read_text() == "x"


@pytest.mark.parametrize("name", ["", ".", "..", "../victim", "/tmp/victim", "a/b", ".hidden",
                                  "x" * 101])
def test_a_scenario_name_never_becomes_a_path(tmp_path, monkeypatch, capsys, name):
    from hera_sym.sim.scenarios import load_scenario

    monkeypatch.chdir(tmp_path)
    text = (load_scenario("decoupling-speed").path.read_text()
            .replace('name = "decoupling-speed"', f"name = {json.dumps(name)}"))
    assert json.dumps(name) in text
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(DataError, match="name"):
        load_scenario(path)
    assert main(["sim", str(path)]) == 2
    line = _one_line(capsys)
    assert str(path) in line and "name" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.parametrize("kind", ["campaign", "training"])
def test_campaign_and_training_names_are_plain_names(tmp_path, kind):
    from hera_sym.campaigns.definition import load_campaign
    from hera_sym.optimize.tecs_tuner import load_training_set

    load, src = ((load_campaign, load_campaign("stall-protection").path) if kind == "campaign"
                 else (load_training_set, load_training_set().path))
    text = src.read_text()
    head, rest = text.split("\nname = ", 1)
    path = tmp_path / "f.toml"
    path.write_text(head + '\nname = "../elsewhere"\n' + rest.split("\n", 1)[1])
    with pytest.raises(DataError, match=r"name: '\.\./elsewhere' is not a plain name"):
        load(path)


def test_a_file_name_that_is_not_a_plain_name_needs_a_name_key(tmp_path):
    from hera_sym.sim.scenarios import load_scenario

    path = tmp_path / "my scenario.toml"
    path.write_text(load_scenario("decoupling-speed").path.read_text()
                    .replace('name = "decoupling-speed"\n', ""))
    with pytest.raises(DataError, match=r"name \(none given: the file name\)"):
        load_scenario(path)


def test_gains_refuses_a_foreign_folder_before_the_design(tmp_path, capsys):
    from hera_sym.cli.main import main as hera_main

    out = tmp_path / "g"
    out.mkdir()
    (out / "thesis.tex").write_text("mine")
    assert hera_main(["gains", "--out", str(out)]) == 2
    assert "thesis.tex" in _one_line(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]


def test_the_committed_gain_set_is_an_output_of_hera_gains():
    from hera_sym.model.data import DEFAULT_DATASET

    folder = DEFAULT_DATASET / "gains"
    written_by, files = read_manifest(folder)
    assert written_by == "hera-sym gains"
    assert files == {p.name for p in folder.iterdir()} - {MANIFEST}
    check_output_folder(folder, "hera-sym gains", "--out")  # make tables may replace it


def test_a_file_added_during_the_run_keeps_both(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    with pytest.raises(OutputError, match="changed during the run"):
        with staged_folder(target, "hera-sym sim") as tmp:
            (tmp / "result.csv").write_text("1")
            (target / "added.txt").write_text("meanwhile")
    assert sorted(p.name for p in target.iterdir()) == ["added.txt"]
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("out.new-")]
    assert len(kept) == 1 and (kept[0] / "result.csv").read_text() == "1"


def test_nothing_is_published_after_an_interrupt(tmp_path):
    """A swallowed interrupt (recorded by the guard, its exception dropped on the way) stops
    both writers before the rename."""
    def swallowed():
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            pass

    for make in (lambda: staged_folder(tmp_path / "d", "hera-sym sim"),
                 lambda: staged_file(tmp_path / "f.toml")):
        with pytest.raises(KeyboardInterrupt), interrupts.guard(), make() as tmp:
            swallowed()
            target = tmp / "x" if tmp.is_dir() else tmp
            target.write_text("half")
    assert list(tmp_path.iterdir()) == []


def test_tune_refuses_to_overwrite_its_training_set(tmp_path, capsys):
    from hera_sym.optimize.tecs_tuner import load_training_set

    path = tmp_path / "T.toml"
    path.write_text(load_training_set().path.read_text())
    before = path.read_text()
    assert main(["tune", str(path), "--out", str(path)]) == 2
    assert "training set" in _one_line(capsys)
    assert path.read_text() == before


def test_fmu_refuses_a_folder_before_the_build(tmp_path, capsys):
    (tmp_path / "x.fmu").mkdir()
    assert main(["fmu", "--out", str(tmp_path / "x.fmu")]) == 2
    assert "is a folder" in _one_line(capsys)


# -- temporaries of a killed run -----------------------------------------------------------
def _dead_pid():
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_killed_run_leaves_no_temporary_after_the_next_run(tmp_path):
    """A temporary folder or file of a process that ended without cleaning up (kill -9) is
    removed by the next command writing the same target on this host; one of a live process
    (here this one, and pid 1) and one of another name stay."""
    import os
    import socket

    host = socket.gethostname()
    dead = _dead_pid()
    stale_dir = tmp_path / f".out.{host}-{dead}.abc123.tmp"
    stale_dir.mkdir()
    (stale_dir / "big.csv").write_text("x" * 1000)
    stale_file = tmp_path / f".summary.json.{host}-{dead}.def456.tmp"
    stale_file.write_text("{")
    live = [tmp_path / f".out.{host}-{os.getpid()}.aaa.tmp", tmp_path / f".out.{host}-1.bbb.tmp",
            tmp_path / f".other.{host}-{dead}.ccc.tmp"]
    for p in live:
        p.mkdir()
    with staged_folder(tmp_path / "out", "hera-sym test") as tmp:
        (tmp / "a.txt").write_text("a")
    with staged_file(tmp_path / "summary.json") as tmp:
        tmp.write_text("{}")
    assert not stale_dir.exists() and not stale_file.exists()
    assert all(p.is_dir() for p in live)
    assert (tmp_path / "out" / "a.txt").read_text() == "a"


def test_a_write_error_names_the_users_path_not_the_temporary(tmp_path):
    """Disk full (ENOSPC) while the set is written: the error names the file the user asked
    for, never the hidden temporary it was being written to; nothing is left behind."""
    import errno

    with pytest.raises(OutputError) as err:
        with staged_file(tmp_path / "a.csv") as tmp:
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
    assert str(err.value) == f"{tmp_path / 'a.csv'}: cannot be written (No space left on device)"
    with pytest.raises(OutputError) as err:
        with staged_folder(tmp_path / "out", "hera-sym test") as tmp:
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp / "timeseries.csv"))
    assert str(err.value).startswith(f"{tmp_path / 'out' / 'timeseries.csv'}: cannot be written")
    assert ".tmp" not in str(err.value)
    with pytest.raises(FileNotFoundError):  # an error about another file is left alone
        with staged_file(tmp_path / "b.csv"):
            open(tmp_path / "missing-input.csv").close()
    assert list(tmp_path.iterdir()) == []


def test_a_file_browsers_litter_does_not_make_an_output_folder_foreign(tmp_path):
    """macOS Finder leaves .DS_Store in every folder it shows: an earlier output holding one
    is still the command's own (the litter goes with the old set); a user's file is not."""
    target = tmp_path / "out"
    with staged_folder(target, "hera-sym test") as tmp:
        (tmp / "a.txt").write_text("1")
    (target / ".DS_Store").write_bytes(b"\0\0\0\1Bud1")
    with staged_folder(target, "hera-sym test") as tmp:
        (tmp / "a.txt").write_text("2")
    assert (target / "a.txt").read_text() == "2"
    (target / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="notes.txt"):
        check_output_folder(target, "hera-sym test", "--out")


def test_an_interrupt_between_the_two_renames_of_the_fallback_waits(tmp_path, monkeypatch):
    """Where the system cannot swap two folders, publishing is two renames (the old set
    aside, the new one in place): a Ctrl-C between them waits until both are done, so the
    new set is published and the interrupt then raised (before: the new set was deleted
    with the temporary and the target was gone)."""
    import os

    import hera_sym.core.outputs as outputs

    target = tmp_path / "out"
    with staged_folder(target, "hera-sym test") as tmp:
        (tmp / "a.txt").write_text("old")
    monkeypatch.setattr(outputs, "exchange", lambda a, b: False)  # no renameat2 here
    real = os.rename
    calls = []

    def rename(a, b):
        real(a, b)
        calls.append(b)
        if len(calls) == 1 and str(b).endswith("set"):  # the old set is aside: Ctrl-C now
            os.kill(os.getpid(), signal.SIGINT)
    monkeypatch.setattr(outputs.os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        with staged_folder(target, "hera-sym test") as tmp:
            (tmp / "a.txt").write_text("new")
    assert (target / "a.txt").read_text() == "new"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith((".tmp", ".old"))]


def test_a_publish_killed_between_its_renames_gives_the_old_set_back(tmp_path):
    """kill -9 between the two renames of the fallback publish leaves the old set in a
    tagged ``.old`` folder and no target: the next command writing there puts it back (and
    then replaces it as usual) instead of deleting it with the leftovers."""
    import socket

    target = tmp_path / "out"
    with staged_folder(target, "hera-sym test") as tmp:
        (tmp / "a.txt").write_text("old")
    old = tmp_path / f".out.{socket.gethostname()}-{_dead_pid()}.abc.old"
    old.mkdir()
    target.rename(old / "set")
    assert remove_stale_temporaries(tmp_path, "out") == [old]
    assert (target / "a.txt").read_text() == "old" and not old.exists()


def test_a_write_error_about_a_file_moved_into_the_temporary_names_the_users_path(tmp_path):
    import errno

    with pytest.raises(OutputError) as err:
        with staged_folder(tmp_path / "out", "hera-sym test") as tmp:
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "src.csv"),
                          None, str(tmp / "a.csv"))
    assert str(err.value).startswith(f"{tmp_path / 'out' / 'a.csv'}: cannot be written")


def _table_set(folder, text):
    with staged_files(folder) as tmp:
        for name in ("a.csv", "b.csv", "c.csv"):
            (tmp / name).write_text(text)


def test_a_set_of_files_added_to_a_folder_survives_an_interrupt_during_its_renames(
        tmp_path, monkeypatch):
    """The envelope tables go into the dataset folder, beside its other data, one rename a
    file: a Ctrl-C after the first rename waits until the last one, so the folder never
    holds old and new tables side by side (before: two old tables stayed beside a new one)."""
    import os

    import hera_sym.core.outputs as outputs

    _table_set(tmp_path, "old")
    (tmp_path / "mine.toml").write_text("kept")
    real, calls = os.replace, []

    def replace(a, b):
        real(a, b)
        calls.append(b)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)
    monkeypatch.setattr(outputs.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        _table_set(tmp_path, "new")
    assert len(calls) == 3
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == {
        "a.csv": "new", "b.csv": "new", "c.csv": "new", "mine.toml": "kept"}


def test_a_set_of_files_names_the_users_paths_and_replaces_nothing_on_an_error(tmp_path):
    """A write error names the file in the folder, not the temporary; a table name that is a
    folder there is refused before any file is replaced."""
    import errno

    _table_set(tmp_path, "old")
    with pytest.raises(OutputError) as err:
        with staged_files(tmp_path) as tmp:
            (tmp / "a.csv").write_text("new")
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp / "b.csv"))
    assert str(err.value) == f"{tmp_path / 'b.csv'}: cannot be written (No space left on device)"
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(OutputError, match=r"d\.csv is a folder, expected a file name"):
        with staged_files(tmp_path) as tmp:
            for name in ("a.csv", "b.csv", "d.csv"):
                (tmp / name).write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.csv", "c.csv", "d.csv"]
    assert all((tmp_path / n).read_text() == "old" for n in ("a.csv", "b.csv", "c.csv"))


@pytest.mark.parametrize("module", ["envelope", "campaign", "mission", "scenario"])
def test_a_figure_is_written_whole_or_not_at_all(tmp_path, monkeypatch, module):
    """``hera-sym envelope --plot``, ``mc --plot`` and the mission's and a run's figures are
    saved through a temporary file: a kill while matplotlib writes leaves the figure before,
    never a truncated PNG (they were written straight to their names)."""
    import importlib
    from pathlib import Path

    from hera_sym.plots.envelope import new_figure

    mod = importlib.import_module(f"hera_sym.plots.{module}")
    save = mod.save_figure if module == "envelope" else mod._save
    target = tmp_path / "fig.png"
    fig = new_figure(figsize=(2, 2))
    fig.add_subplot().plot([0.0, 1.0])
    args = (fig, target, 50) if module == "envelope" else (fig, target)
    save(*args)
    good = target.read_bytes()
    assert good.startswith(b"\x89PNG") and good.endswith(b"IEND\xaeB`\x82")

    def killed(fname, **kw):  # matplotlib had written a part when the signal came
        Path(fname).write_bytes(good[:100])
        raise KeyboardInterrupt
    monkeypatch.setattr(fig, "savefig", killed)
    with pytest.raises(KeyboardInterrupt):
        save(*args)
    assert target.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


@pytest.mark.parametrize("suffix", [".png", ".svg", ".pdf"])
def test_a_figure_saved_twice_is_the_same_bytes(tmp_path, suffix):
    """No creation date in the file (matplotlib stamps one into SVG and PDF by default)."""
    from hera_sym.plots.envelope import new_figure, save_figure

    fig = new_figure(figsize=(2, 2))
    fig.add_subplot().plot([0.0, 1.0])
    save_figure(fig, tmp_path / f"a{suffix}", 50)
    save_figure(fig, tmp_path / f"b{suffix}", 50)
    assert (tmp_path / f"a{suffix}").read_bytes() == (tmp_path / f"b{suffix}").read_bytes()


@pytest.mark.parametrize(("name", "content", "words"), [
    ("notes.txt", "my notes\n", "expected a controller file name ending in .toml"),
    ("notes.toml", 'title = "my notes"\n', "exists and is not a controller file"),
    ("empty.toml", "", "exists and is not a controller file"),
    ("results/", None, "is a folder"),
])
def test_tune_writes_only_a_controller_file(tmp_path, capsys, name, content, words):
    """`tune --out` wrote the tuned controller over any file it was given (a user's notes,
    another training set) and, for `--out results/`, a file named results: an --out that is
    not a .toml name, a folder or an existing file that is not a controller file is refused
    in one line, before any work, and left as it was."""
    from hera_sym.optimize.tecs_tuner import load_training_set

    training = tmp_path / "T.toml"
    training.write_text(load_training_set().path.read_text())
    out = tmp_path / name
    if content is not None:
        out.write_text(content)
    arg = str(out) + ("/" if name.endswith("/") else "")
    assert main(["tune", str(training), "--max-iter", "1", "--out", arg]) == 2
    assert words in _one_line(capsys)
    if content is not None:
        assert out.read_text() == content
    else:
        assert not out.exists()


def test_tune_replaces_a_controller_file(tmp_path, capsys):
    """An existing controller file named by --out is replaced by the tuned one."""
    from hera_sym.control.parameters import read_controller_file
    from hera_sym.optimize.tecs_tuner import load_training_set

    training = tmp_path / "T.toml"
    training.write_text(load_training_set().path.read_text())
    out = tmp_path / "c.toml"
    out.write_text('K = { value = 0.05, unit = "1/s" }\n')
    assert main(["tune", str(training), "--max-iter", "1", "--params", "K", "--out",
                 str(out)]) == 0
    capsys.readouterr()
    assert len(read_controller_file(out)) > 1  # every key, as tune writes it


@pytest.mark.parametrize("args", [
    ["sim", "decoupling-speed", "--out", "{new}/a/b"],
    ["mc", "--out", "{new}/a/b"],
    ["tune", "--out", "{new}/a/b/tuned.toml"],
    ["optimize", "--out", "{new}/a/b"],
    ["envelope", "--write-tables", "{new}/a/b"],
    ["envelope", "--plot", "{new}/a/b.png"],
    ["fmu", "--out", "{new}/a/b.fmu"],
    ["gains", "--out", "{new}/a/b"],
    ["study", "--out", "{new}/a/b"],
])
def test_a_command_that_fails_leaves_no_empty_folders(tmp_path, capsys, args):
    """The writability check before the work made the missing folders of --out (sim, mc,
    tune and optimize left new/a/b behind when the dataset was refused after it, found by a
    review); it now only probes the nearest existing folder, and the writers make the
    folders when they write the output."""
    (tmp_path / "not-a-dataset").mkdir()
    new = tmp_path / "new"
    argv = [a.format(new=new) for a in args] + ["--dataset", str(tmp_path / "not-a-dataset")]
    assert main(argv) != 0
    assert "not-a-dataset" in _one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not-a-dataset"]


def test_an_output_below_a_file_is_refused_before_the_work(tmp_path, capsys):
    (tmp_path / "afile").write_text("mine")
    assert main(["sim", "decoupling-speed", "--out", str(tmp_path / "afile" / "x")]) == 2
    assert _one_line(capsys).endswith(f"--out {tmp_path / 'afile' / 'x'}: "
                                      f"{tmp_path / 'afile'} is not a folder")
    assert (tmp_path / "afile").read_text() == "mine"


def test_the_folders_an_output_needs_are_made_with_it_and_removed_on_failure(tmp_path):
    """staged_file and staged_folder make the missing folders of their target when the output
    is written; an interrupt in the block removes those they made (still empty), never one
    that was there."""
    (tmp_path / "kept").mkdir()
    target = tmp_path / "kept" / "a" / "b" / "c.txt"
    with pytest.raises(KeyboardInterrupt), staged_file(target) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["kept"]
    with staged_file(target) as tmp:
        tmp.write_text("whole")
    assert target.read_text() == "whole"
    folder = tmp_path / "kept" / "x" / "y"
    with pytest.raises(KeyboardInterrupt), staged_folder(folder, "test") as tmp:
        (tmp / "f.txt").write_text("half")
        raise KeyboardInterrupt
    assert not (tmp_path / "kept" / "x").exists()
    with staged_files(folder) as tmp:
        (tmp / "f.txt").write_text("whole")
    assert (folder / "f.txt").read_text() == "whole"


@pytest.mark.parametrize("writer", ["file", "folder", "files"])
def test_a_path_through_a_new_folder_and_back_never_removes_the_users_folder(tmp_path,
                                                                            monkeypatch,
                                                                            writer):
    """new/../keep/sub: the folders were taken as written, so 'new/../keep' counted as
    missing while 'new' was, and the rollback of an interrupted write removed the user's
    (empty) keep and left 'new' behind (found by a review). The path is resolved first and
    only the folders this write made are removed; a finished write makes no 'new'."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep").mkdir()
    target = {"file": "new/../keep/sub/out.txt", "folder": "new/../keep/sub/set",
              "files": "new/../keep/sub"}[writer]

    def staged():
        if writer == "file":
            return staged_file(target)
        return staged_folder(target, "test") if writer == "folder" else staged_files(target)

    with pytest.raises(KeyboardInterrupt), staged() as tmp:
        (tmp if writer == "file" else tmp / "f.txt").write_text("half")
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["keep"]
    with staged() as tmp:
        (tmp if writer == "file" else tmp / "f.txt").write_text("whole")
    assert not (tmp_path / "new").exists()
    assert [p.read_text() for p in (tmp_path / "keep").rglob("*.txt")] == ["whole"]


def test_the_writability_check_probes_the_folder_a_path_resolves_to(tmp_path, monkeypatch):
    """--out new/../afile/x: the probe went to the nearest existing folder as written (tmp)
    and passed; resolved, the path lies below a file and is refused before the work."""
    from hera_sym.cli.common import UsageError, check_writable

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("mine")
    with pytest.raises(UsageError, match="afile is not a folder"):
        check_writable(Path("new/../afile/x"), "--out new/../afile/x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_a_loop_of_links_is_refused_in_one_line_naming_the_flag(tmp_path, monkeypatch, capsys):
    """Resolving the output's path raised RuntimeError on a loop of links: a traceback
    (found by a review). One line naming the flag, nothing written."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "loop").symlink_to("loop")
    (tmp_path / "loop.toml").symlink_to("loop.toml")
    for argv in (["sim", "decoupling-speed", "--out", "loop/x"],
                 ["envelope", "--write-tables", "loop/tables"],
                 ["gains", "--out", "g", "--plots", "loop/p"],
                 ["tune", "--max-iter", "1", "--out", "loop.toml"],
                 ["mc", "--runs", "1", "--out", "m", "--controller", "loop"]):
        assert main(argv) == 2
        line = _one_line(capsys)
        assert f"{argv[-2]} {argv[-1]}" in line and "cannot be resolved" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["loop", "loop.toml"]


def test_a_folder_that_cannot_be_made_is_named_as_the_user_gave_it(tmp_path, monkeypatch):
    """Through a link to another folder, a folder below a file there cannot be made: the
    message named the link's target, a path the user never typed (found by a review)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "afile").write_text("mine")
    (tmp_path / "link").symlink_to("elsewhere")
    with pytest.raises(OutputError) as err:
        with staged_file(Path("link/afile/sub/x.txt")) as tmp:
            tmp.write_text("x")
    assert str(err.value).startswith("link/afile/sub: cannot be made"), err.value
    assert (tmp_path / "elsewhere" / "afile").read_text() == "mine"
