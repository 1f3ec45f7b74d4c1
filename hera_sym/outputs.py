"""Write a set of output files whole or not at all.

A command that writes several files that belong together (the gain set of ``hera gains``, the
envelope tables of ``hera envelope --write-tables``) writes them into a fresh temporary
folder beside the target and publishes the finished set in one step, so a kill at any moment
leaves either the old set or the new one:

* :func:`staged_folder` replaces a whole folder. On Linux the two folders are swapped by one
  ``renameat2(RENAME_EXCHANGE)`` call (atomic); elsewhere, or on a file system without it, the
  old folder is first renamed aside (``.<name>.<random>.old``) and removed after the new one
  is in place -- a kill between the two renames leaves the old set under that name and no
  folder at the target, never a mix.
* :func:`staged_files` adds files to a folder that holds other data too (the dataset folder):
  every file is written in full first, then each is renamed into place (``os.replace``,
  atomic per file).

Temporary folders left by a kill are named ``.<target>.<random>.tmp`` and can be deleted.
"""

from __future__ import annotations

import ctypes
import errno
import os
import shutil
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _temporary_folder(parent, name):
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".tmp", dir=parent))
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
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
    os.rename(target, old / "set")
    os.rename(tmp, target)
    shutil.rmtree(old, ignore_errors=True)
    return target


@contextmanager
def staged_folder(target):
    """Context manager: yield an empty temporary folder beside ``target``; when the block
    ends normally it replaces ``target`` whole, when it raises (or is interrupted) it is
    removed and ``target`` is untouched.

    Parameters
    ----------
    target : str or Path
        The folder the set belongs in; its parent is created if needed.
    """
    target = Path(target).absolute()
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_folder(target.parent, target.name)
    try:
        yield tmp
        publish_folder(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextmanager
def staged_files(folder):
    """Context manager: yield a temporary folder inside ``folder``; when the block ends
    normally every file written there is renamed into ``folder`` (each file replaced whole),
    when it raises nothing in ``folder`` changes."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_folder(folder, "hera-output")
    try:
        yield tmp
        for path in sorted(tmp.iterdir()):
            os.replace(path, folder / path.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
