"""Write a set of output files whole or not at all.

A command that writes several files that belong together (the gain set of ``hera-sym gains``, the
envelope tables of ``hera-sym envelope --write-tables``) writes them into a fresh temporary
folder beside the target and publishes the finished set in one step, so a kill at any moment
leaves either the old set or the new one:

* :func:`staged_folder` replaces a whole folder. On Linux the two folders are swapped by one
  ``renameat2(RENAME_EXCHANGE)`` call (atomic); elsewhere, or on a file system without it, the
  old folder is first renamed aside (``.<name>.<random>.old``) and removed after the new one
  is in place -- a kill between the two renames leaves the old set under that name and no
  folder at the target, never a mix.
* :func:`staged_files` adds files to a folder that holds other data too (the dataset folder):
  every file is written in full first, then each is renamed into place (``os.replace``,
  atomic per file; Ctrl-C and SIGTERM wait for the last rename, and a name that is a folder
  there is refused before the first).

A replaced folder is one of the command's own outputs, never a folder of the user's: every
folder :func:`staged_folder` writes holds a manifest (:data:`MANIFEST`: which command wrote it
and its files), and :func:`check_output_folder` -- called before any work is done, and again
just before the swap -- refuses a folder that holds anything else (files the command did not
write, another command's output), the current folder and the folders that hold it. Single
files are written the same way by :func:`staged_file`. Nothing is published once an interrupt
was received (:func:`hera_sym.core.interrupts.raise_pending`).

The missing folders above an output are made when it is written, not before the work
(:func:`new_folders`, which :func:`staged_folder` and :func:`staged_file` use): a command that
fails or is interrupted leaves no empty folders behind; :func:`nearest_folder` is where a
command checks, before its work, that it will be able to write them.

Temporaries are named ``.<target>.<host>-<pid>.<random>.tmp``; one left by a process that was
killed (``kill -9``) is removed by the next command that writes the same target on that host
(:func:`remove_stale_temporaries`), and any can be deleted by hand.

A folder that a command fills over a long time (a campaign's records) is held with
:func:`folder_lock` for the command's lifetime: a second command on the same folder is refused
at once instead of mixing its records in.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import glob
import json
import os
import shutil
import socket
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from hera_sym.core.errors import HeraError
from hera_sym.core.interrupts import deferred, raise_pending
from hera_sym.core.workers import process_exists

MANIFEST = ".hera-output.json"  # in every folder staged_folder writes: {"written_by", "files"}
# files a file browser leaves in any folder it shows: not the user's data, replaced with the set
OS_LITTER = frozenset({".DS_Store", "Thumbs.db", "desktop.ini"})
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _owner_tag():
    """This process's part of a temporary's name: host and process id."""
    return f"{socket.gethostname()}-{os.getpid()}"


def _temporary_prefix(name):
    return f".{name}.{_owner_tag()}."


def remove_stale_temporaries(parent, name):
    """Remove the temporaries of ``name`` in ``parent`` (``.<name>.<host>-<pid>.*.tmp``, and
    the ``.old`` folder of a publish cut short)
    left by a process of this host that has ended (killed with ``kill -9``, or a lost
    power): a later run cleans up what a killed one could not. Returns the paths removed."""
    host, removed = socket.gethostname(), []
    try:
        pattern = f".{glob.escape(name)}.{glob.escape(host)}-*"
        entries = [p for p in Path(parent).glob(pattern) if p.suffix in (".tmp", ".old")]
    except OSError:
        return removed
    for path in entries:
        rest = path.name[len(f".{name}.{host}-"):]
        pid = rest.split(".", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or process_exists(int(pid)):
            continue
        target = Path(parent) / name
        if path.suffix == ".old" and (path / "set").is_dir() and not target.exists():
            os.rename(path / "set", target)  # killed between the two renames: the old set back
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
        removed.append(path)
    return removed


def _temporary_folder(parent, name):
    remove_stale_temporaries(parent, name)
    tmp = Path(tempfile.mkdtemp(prefix=_temporary_prefix(name), suffix=".tmp", dir=parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; the result is not
    return tmp


def exchange(a, b):
    """Swap the paths ``a`` and ``b`` atomically (Linux ``renameat2`` with
    ``RENAME_EXCHANGE``).

    Returns
    -------
    bool
        False when the platform, the C library or the file system does not support it
        (nothing was changed then).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # glibc < 2.28, musl
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err), str(b))


def publish_folder(tmp, target):
    """Put the finished folder ``tmp`` in the place of ``target`` (see the module docstring);
    ``tmp`` and ``target`` must be on the same file system (siblings)."""
    tmp, target = Path(tmp), Path(target)
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "not a folder", str(target))
    if not target.exists():
        try:
            os.rename(tmp, target)
            return target
        except OSError as err:  # created meanwhile by another run: swap with it below
            if err.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
    if exchange(tmp, target):
        shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the old set
        return target
    old = Path(tempfile.mkdtemp(prefix=_temporary_prefix(target.name), suffix=".old",
                                dir=target.parent))  # tagged: a kill's leftover is cleaned up
    try:
        with deferred():  # an interrupt between the two renames waits: never neither set
            try:
                os.rename(target, old / "set")
            except OSError:
                old.rmdir()
                raise
            try:
                os.rename(tmp, target)
            except OSError:
                os.rename(old / "set", target)  # the old set back in place
                old.rmdir()
                raise
    finally:
        shutil.rmtree(old, ignore_errors=True)  # after: Ctrl-C need not wait for a delete
    return target


class OutputError(HeraError):
    """An output folder or file cannot be written as asked (it holds what the command did not
    write, it is the current folder, ...)."""


def read_manifest(folder):
    """``(written_by, files)`` of the manifest in ``folder``; ``(None, set())`` without one."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
        return str(data["written_by"]), {str(n) for n in data["files"]}
    except (OSError, ValueError, KeyError, TypeError):
        return None, set()


def write_manifest(folder, owner, names):
    """Write the manifest of ``folder``: the command ``owner`` wrote it, and ``names`` are its
    files (:func:`check_output_folder` accepts them, and nothing else, on the next run)."""
    text = json.dumps({"written_by": owner, "files": sorted(names)}, indent=1) + "\n"
    write_text_whole(Path(folder) / MANIFEST, text)  # a kill leaves the old one or this


def check_output_folder(target, owner, flag, new=()):
    """Check that the command ``owner`` (e.g. ``"hera-sym sim"``) may replace the folder
    ``target`` whole; raises :class:`OutputError` naming ``flag`` when it may not.

    It may when ``target`` does not exist, is empty, or holds only the files listed in the
    manifest of an earlier output of ``owner`` (:func:`write_manifest`; a folder a command
    appends to, a campaign's, holds one from its start) and the names in ``new``, the set
    about to be published, besides temporaries of its own (``.<name>.<tag>.tmp``, a killed
    write's). It
    may not when ``target`` is a file, the current folder or a folder that holds it, or holds
    anything else.
    """
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise OutputError(f"{flag}: {target} is a file, expected a folder")
    try:
        full, here = resolved(target), Path.cwd().resolve()
    except OutputError as err:
        raise OutputError(f"{flag}: {err}") from None
    if full == here or full in here.parents:
        raise OutputError(f"{flag}: {target} is the current folder or holds it; {owner} "
                          "writes a folder of its own: name a new folder below it")
    if not target.is_dir():
        return
    written_by, files = read_manifest(target)
    entries = {p.name for p in target.iterdir()
               if not (p.name.startswith(".") and p.name.endswith(".tmp"))} - {MANIFEST} \
        - OS_LITTER
    if written_by is not None and written_by != owner and entries:
        raise OutputError(f"{flag}: {target} holds the output of {written_by}, not of "
                          f"{owner}; name another folder")
    foreign = sorted(entries - files - set(new))
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3
                                          else "")
        raise OutputError(f"{flag}: {target} holds files that {owner} did not write ({shown}); "
                          "name a new or empty folder")


def resolved(path):
    """``path`` resolved (links followed, ``..`` taken); :class:`OutputError` naming it
    when it cannot be (a loop of links)."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError) as err:  # Python 3.11 raises RuntimeError on a loop
        raise OutputError(f"{path}: cannot be resolved ({err})") from None


def nearest_folder(path):
    """The nearest existing path at or above ``path`` (resolved: ``new/../mine`` is
    ``mine``): the folder the missing folders of an output would be made in (it may be a
    file: then no folder can be)."""
    path = resolved(path)
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


@contextmanager
def new_folders(folder, shown=None):
    """Context manager: ``folder`` and its missing parents made for the block (an output is
    written into them), and those this call made, still empty, removed again when the block
    raises (or is interrupted), innermost first. The path is resolved first (``new/../mine``
    is ``mine``, never removed), and a folder is counted as made only when this call's mkdir
    made it (not when another process did meanwhile). Errors name ``shown`` (default
    ``folder``), the path as the user gave it."""
    shown = Path(folder if shown is None else shown)
    folder = resolved(folder)
    missing, up = [], folder
    while not os.path.lexists(up) and up != up.parent:
        missing.append(up)
        up = up.parent
    made = []
    try:
        for path in reversed(missing):  # the outermost first
            try:
                path.mkdir()
            except FileExistsError:  # made meanwhile by someone else: not ours to remove
                continue
            except OSError as err:
                raise OutputError(f"{shown}: cannot be made ({err.strerror or err})") from None
            made.append(path)
        if not folder.is_dir():
            raise OutputError(f"{shown}: cannot be made (not a folder)")
        yield
    except BaseException:
        for path in reversed(made):  # the innermost first
            try:
                path.rmdir()
            except OSError:  # not empty (something else is there now), or gone
                break
        raise


@contextmanager
def staged_folder(target, owner, flag=None):
    """Context manager: yield an empty temporary folder beside ``target``; when the block
    ends normally it replaces ``target`` whole, when it raises (or is interrupted) it is
    removed and ``target`` is untouched.

    Parameters
    ----------
    target : str or Path
        The folder the set belongs in; its missing parents are made (:func:`new_folders`:
        removed again when the block raises). It must pass
        :func:`check_output_folder` (call that before the work too, so none is lost).
    owner : str
        The command that writes the set (``"hera-sym sim"``), recorded in the manifest.
    flag : str, optional
        How the user named the folder, for the messages (default ``target``).
    """
    flag = flag or str(target)
    shown, target = Path(target), resolved(target)
    check_output_folder(target, owner, flag)
    with new_folders(target.parent, shown.parent):
        try:
            tmp = _temporary_folder(target.parent, target.name)
        except OSError as err:
            raise OutputError(f"{flag}: {target} cannot be written ({err.strerror or err})") \
                from None
        with _staged_into(tmp, target, owner, flag) as staged:
            yield staged


@contextmanager
def _staged_into(tmp, target, owner, flag):
    """The body of :func:`staged_folder`: its set written into ``tmp`` and published."""
    try:
        with _errors_named(tmp, target):
            yield tmp
            names = sorted(p.name for p in tmp.iterdir() if p.name != MANIFEST)
            write_manifest(tmp, owner, names)
        raise_pending()  # an interrupt swallowed on the way: publish nothing
        try:
            check_output_folder(target, owner, flag, new=names)  # changed meanwhile?
        except OutputError as err:
            kept = Path(tempfile.mkdtemp(prefix=f"{target.name}.new-", dir=target.parent))
            os.rename(tmp, kept)  # onto the empty folder just made: the results are kept
            raise OutputError(f"{err} (it changed during the run; the results are in "
                              f"{kept})") from None
        with _errors_named(tmp, target):
            publish_folder(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextmanager
def staged_file(path):
    """Context manager: yield a temporary path beside ``path`` to write one file into; when
    the block ends normally it is renamed onto ``path`` (replaced whole, the umask's
    permissions), when it raises (or is interrupted) it is removed and ``path`` is untouched.
    Its missing folders are made (:func:`new_folders`: removed again when the block raises).
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path} is a folder, expected a file name")
    # the folder resolved (new/../mine is mine: no missing 'new' to walk through), the file's
    # own name kept (a link there is replaced, not its target)
    parent = resolved(path.absolute().parent)
    with new_folders(parent, path.parent):
        remove_stale_temporaries(parent, path.name)
        try:
            fd, tmp = tempfile.mkstemp(prefix=_temporary_prefix(path.name), suffix=".tmp",
                                       dir=parent)
        except OSError as err:
            raise OutputError(f"{path}: cannot be written ({err.strerror or err})") from None
        os.close(fd)
        with _renamed_onto(Path(tmp), parent / path.name, path) as staged:
            yield staged


@contextmanager
def _renamed_onto(tmp, final, shown):
    """The body of :func:`staged_file`: ``tmp`` renamed onto ``final`` when the block ends
    (errors name ``shown``, the path as the user gave it)."""
    try:
        with _errors_named(tmp, shown):
            yield tmp
            raise_pending()
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, final)
    finally:
        tmp.unlink(missing_ok=True)


@contextmanager
def _errors_named(tmp, target):
    """An OSError about the temporary ``tmp`` (or a file in it) becomes an
    :class:`OutputError` naming ``target``, the path the user asked for."""
    try:
        yield
    except OSError as err:
        names = [str(n) for n in (err.filename, err.filename2) if n is not None]
        inside = [n for n in names if n == str(tmp) or n.startswith(str(tmp) + os.sep)]
        if not inside:
            raise
        inner = Path(inside[0]).relative_to(tmp)
        shown = target / inner if str(inner) != "." else target
        raise OutputError(f"{shown}: cannot be written ({err.strerror or err})") from None


def write_text_whole(path, text):
    """Write ``text`` (UTF-8) to ``path`` whole or not at all (:func:`staged_file`)."""
    with staged_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


@contextmanager
def staged_files(folder):
    """Context manager: yield a temporary folder inside ``folder``; when the block ends
    normally every file written there is renamed into ``folder`` (each file replaced whole),
    when it raises nothing in ``folder`` changes. An error about a temporary file names the
    file in ``folder``; a name that is a folder there is refused before any file is replaced;
    Ctrl-C or SIGTERM during the renames waits until the set is in place (only a kill -9
    between two renames, microseconds apart, could leave old and new files side by side).
    A missing ``folder`` is made (:func:`new_folders`: removed again when the block raises)."""
    shown, folder = Path(folder), resolved(folder)  # named as given, used resolved
    with new_folders(folder, shown):
        tmp = _temporary_folder(folder, "hera-output")
        try:
            with _errors_named(tmp, shown):
                yield tmp
            raise_pending()
            paths = sorted(tmp.iterdir())
            for path in paths:
                if (folder / path.name).is_dir():
                    raise OutputError(f"{shown / path.name} is a folder, expected a file name")
            with deferred():
                for path in paths:
                    os.replace(path, folder / path.name)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def folder_lock(folder, owner, flag=None):
    """Context manager: hold an exclusive lock on ``folder`` (an existing folder) while the
    block runs; raises :class:`OutputError` naming ``flag`` at once when another process holds
    it. The lock is the folder's own (``flock`` on its descriptor; no lock file is left): the
    system releases it when the holder ends, however it ends."""
    flag = flag or str(folder)
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(f"{flag}: {folder} is in use by another {owner} running now; "
                              "wait for it to end or choose another folder") from None
        yield
    finally:
        os.close(fd)  # releases the lock
