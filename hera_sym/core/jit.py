"""CasADi functions compiled to C shared libraries, cached by what they are made of.

One builder for every compiled library (the simulator's closed loop, the tuner's phase):
:func:`compiled_libraries` returns the paths of libraries under ``cache_dir()/jit``, keyed by
a hash of a small *key* function (the function before its derivatives) in CasADi's
serialized form (its graph, constants and names, three times faster to make than its C
source), :data:`JIT_VERSION`, CasADi's version, the flags and the compiler (and, where that
quick key is not found, by a stable form of it that what CasADi has cached in the process
does not change, the quick name then linked to it); a library
missing from the cache is generated (its derivative functions only then), compiled in two
lanes and renamed into place, whole or not at all. ``casadi.external`` finds a function's
derivatives in the same library by CasADi's names (``jac_f``, ``adj1_f``).

CasADi's C code is compiled as it is written but for four functions (:func:`fast_helpers`):
hypot, log1p, tanh and exp take a shortcut where their correctly rounded result is known
without the C library's call, as it mostly is in the smooth limiters of every table query.
The results are the same to the bit; a right-hand side and an output point cost about a
sixth and a fifth less (docs/benchmarks.md, item (9)).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import tempfile
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import casadi as ca

from hera_sym.core.cbuild import CompilerGroup, CompilerNotFound, cache_dir, find_compiler

JIT_FLAGS = ("-O1",)  # C compiler flags of a library's units (quick to compile: the Jacobians)
# ... and of its hot units, evaluated at every step or output point of a run (the ODE's
# right-hand side, the outputs): 14-15 % faster than -O1 and the same results to the bit (no
# -march, so no fused multiply-adds), 0.2 s more each to compile, in the other lane than the
# Jacobian's (docs/benchmarks.md)
HOT_FLAGS = ("-O3",)
# ... and of its cold units, evaluated once a run (the start's solves): half the compile time
# of -O1 for a tenth more time a start (docs/benchmarks.md, item 15)
COLD_FLAGS = ("-O0",)
LANES = 2  # compiles at a time (the machine's two cores)
JIT_VERSION = "8"  # bump when what a library holds changes but its key function does not


def jit_enabled():
    """Whether the closed loop runs compiled (the default) or on CasADi's virtual machine
    (``HERA_JIT=0`` in the environment); the two agree to the integrator's tolerance, not
    to the bit."""
    return os.environ.get("HERA_JIT", "1") != "0"


def merged(f, name=None):
    """``f`` (an SX function) rebuilt with its common subexpressions merged (``casadi.cse``),
    under ``name`` (default its own)."""
    ins = f.sx_in()
    return ca.Function(name or f.name(), ins, ca.cse(f.call(ins)), f.name_in(), f.name_out())


_FAILED = set()  # optional libraries that did not build in this process (not retried)


def compiled_libraries(specs, salt="", optional=(), stable=None):
    """Paths ``{key: str}`` of the compiled libraries of ``specs``, or None (and a warning)
    when there is no C compiler or it fails: the caller falls back to CasADi's VM.

    ``salt``: a text that also keys the libraries, for what they hold beyond their key
    functions' C (the simulator's: the source of the code that rewrites its functions before
    they are generated, :data:`hera_sym.core.bspline_kernels.SOURCE_KEY`).

    ``specs`` maps a key to ``(stem, key, units)``, ``(stem, key, units, link)`` or
    ``(stem, key, units, link, hot)`` or ``(stem, key, units, link, hot, cold)``: the
    library's file stem; what keys the cache, a
    function (serialized) or a text (a hand-written C source); a callable returning ``{unit
    file name: functions or C source text}``, or an iterator of such pairs (each unit then
    compiles while the next is made), called only when the library is not cached yet; the
    linker's arguments (libraries the unit calls, e.g. SUNDIALS for the CVODE
    driver); and the names of the units compiled with :data:`HOT_FLAGS` instead of
    :data:`JIT_FLAGS`, and of those compiled with :data:`COLD_FLAGS`. The link arguments, the
    hot and the cold units key the library too.

    ``optional``: keys of libraries whose failure leaves the others: they are dropped from
    the result (with a warning, and not tried again in this process) and the rest built.

    ``stable``: a function's text that does not change with what CasADi has cached in the
    process (:func:`hera_sym.core.bspline_kernels.stable_key_text`). A library the quick key
    (``Function.serialize()``) does not find is looked for, or built, under the stable key,
    and the quick key's name is made a link to it: a process that differentiated the tables
    first (a trim on the VM) finds the libraries another process built, and pays the stable
    key (0.1 s) only the first time its quick key is seen."""
    try:
        cc = find_compiler()
    except CompilerNotFound:
        return None
    folder = cache_dir() / "jit"
    specs = {k: (*v, (), (), ())[:6] for k, v in specs.items()}
    paths = {k: _library_path(folder, stem, key, cc, _salted(salt, link, hot, cold))
             for k, (stem, key, _, link, hot, cold) in specs.items()}
    dropped = [k for k in optional if k in paths and paths[k] in _FAILED]
    specs = {k: v for k, v in specs.items() if k not in dropped}
    quick = dict(paths)  # the names to link to the stable ones (below)
    if stable is not None:
        for k, (stem, key, _, link, hot, cold) in specs.items():
            if not paths[k].is_file():
                paths[k] = _library_path(folder, stem, _stable(key, stable), cc,
                                         _salted(salt, link, hot, cold))
    missing = {paths[k]: (units(), link, {**dict.fromkeys(hot, HOT_FLAGS),
                                          **dict.fromkeys(cold, COLD_FLAGS)})
               for k, (_, _, units, link, hot, cold) in specs.items()
               if not paths[k].is_file()}
    if missing:
        try:
            _build_libraries(missing, folder, cc)
        except (OSError, subprocess.CalledProcessError) as err:
            # the library whose compile or link failed (_build_libraries names it), else
            # every optional one not built yet
            where = getattr(err, "library", None)
            failed = [k for k in optional if k in specs and paths[k] in missing
                      and where in (None, paths[k])]
            if failed:  # build the others without them
                _FAILED.update(quick[k] for k in failed)
                warnings.warn(f"{', '.join(paths[k].name for k in failed)} not compiled "
                              f"({err}); going on without it", stacklevel=3)
                return compiled_libraries({k: v for k, v in specs.items() if k not in failed},
                                          salt, optional, stable)  # drops one at least
            warnings.warn(f"{', '.join(p.name for p in missing)} not compiled ({err}); "
                          "CasADi's VM is used", stacklevel=4)
            return None
    for k in specs:
        if quick[k] != paths[k]:
            _link(quick[k], paths[k])
    return {k: str(paths[k]) for k in specs}


def _stable(key, stable):
    """``key`` with its functions as their ``stable`` texts (a text stays as it is)."""
    if isinstance(key, str):
        return key
    return tuple(k if isinstance(k, str) else stable(k)
                 for k in (key if isinstance(key, (list, tuple)) else (key,)))


def _link(name, target):
    """Make ``name`` a symbolic link to ``target`` (a file of the same folder), replacing
    it whole; where links cannot be made, nothing (the stable key is then taken again)."""
    tmp = name.with_name(f".{name.name}.{os.getpid()}.{threading.get_ident()}")
    try:
        os.symlink(target.name, tmp)
        os.replace(tmp, name)
    except OSError:
        tmp.unlink(missing_ok=True)


def _salted(salt, link, hot, cold=()):
    """The salt of a library with its link arguments and its hot and cold units (none: as
    it was)."""
    if link:
        salt = f"{salt} {shlex.join(link)}"
    if hot:
        salt = f"{salt} hot {shlex.join(HOT_FLAGS)}: {' '.join(sorted(hot))}"
    if cold:
        salt = f"{salt} cold {shlex.join(COLD_FLAGS)}: {' '.join(sorted(cold))}"
    return salt


def _library_path(folder, stem, key, cc, salt=""):
    h = hashlib.sha256(f"{JIT_VERSION} {ca.__version__} {JIT_FLAGS} {shlex.join(cc)} "
                       f"{salt}".encode())
    h.update(_REWRITE_KEY.encode())  # the rewrite of CasADi's code keys it too
    h.update(_key_text(key).encode())
    return folder / f"{stem}-{h.hexdigest()[:20]}.so"


def _key_text(what):
    """What keys a library: a text as it is; a function (or a sequence of functions and
    texts) by ``Function.serialize()``: its graph, constants (a table's data among them) and
    names, three times faster to make than its C source (the first build in a process pays
    it).
    It leaves out the C body of a ``Function.jit`` function: no key function holds one (the
    tables become C kernels after the key is taken, and the salt keys the code that writes
    them)."""
    if isinstance(what, str):
        return what
    return "\n".join(f if isinstance(f, str) else f.serialize()
                     for f in (what if isinstance(what, (list, tuple)) else (what,)))


def _c_source(what, name="key.c"):
    """The C source of ``what``: a text as it is, or CasADi's code of the functions (one or
    a sequence of them) as the unit ``name`` (whose stem prefixes its helpers' names)."""
    if isinstance(what, str):
        return what
    gen = ca.CodeGenerator(name, {"with_header": False})
    for f in (what if isinstance(what, (list, tuple)) else (what,)):
        gen.add(f)
    return fast_helpers(gen.dump())


# CasADi's C helpers for hypot and log1p, as its code generator writes them, and the same
# functions with a shortcut where the correctly rounded result is known without the libm
# call: hypot(x, y) = |x| when |x| > 2^27 |y| (the exact value exceeds |x| by less than a
# quarter of its last place), log1p(x) = x when |x| < 2^-54 (short of x by less than that).
# The smooth limiters (hera_sym.core.smooth) call both in every table query's clip, where
# they are mostly in these ranges; the results are the same to the bit (the libm rounds these
# cases correctly: tests/test_jit.py compares them over 2e5 random arguments). Decimal
# constants (2^27, 2^-54 to 17 digits) and CasADi's own pre-C99 branch keep the code C89.
_HELPERS = {
    "hypot": ("casadi_real casadi_hypot(casadi_real x, casadi_real y) {\n"
              "/* Pre-c99 compatibility */\n#if __STDC_VERSION__ < 199901L\n"
              "  return sqrt(x*x+y*y);\n#else\n  return hypot(x, y);\n#endif\n}\n",
              "casadi_real casadi_hypot(casadi_real x, casadi_real y) {\n"
              "#if __STDC_VERSION__ < 199901L\n  return sqrt(x*x+y*y);\n#else\n"
              "  casadi_real ax = fabs(x), ay = fabs(y);\n"
              "  if (ax > 134217728.0 * ay) return ax;\n"
              "  if (ay > 134217728.0 * ax) return ay;\n"
              "  return hypot(x, y);\n#endif\n}\n"),
    "log1p": ("casadi_real casadi_log1p(casadi_real x) {\n"
              "/* Pre-c99 compatibility */\n#if __STDC_VERSION__ < 199901L\n"
              "  return log(1+x);\n#else\n  return log1p(x);\n#endif\n}\n",
              "casadi_real casadi_log1p(casadi_real x) {\n"
              "#if __STDC_VERSION__ < 199901L\n  return log(1+x);\n#else\n"
              "  if (fabs(x) < 5.5511151231257827e-17) return x;\n"
              "  return log1p(x);\n#endif\n}\n"),
}
# ... and the libm functions CasADi's code calls directly (``aN=tanh(aM);``), each through a
# wrapper with its shortcut: tanh(x) = sign(x) when |x| >= 22 (1 - tanh(x) < 2e-19 there,
# below a quarter of the last place of 1: a saturated smooth step), exp(x) = 0 when
# x < -746 (below half the least subnormal: a limiter's tail far from its edge, which the
# libm reaches through its underflow handler). Only calls on the right of an assignment are
# rewritten (never a name in a string, nor a helper's own code)
_CALLS = {
    "tanh": "static double hera_tanh(double x) {\n"
            "  return fabs(x) >= 22.0 ? (x > 0.0 ? 1.0 : -1.0) : (tanh)(x);\n}\n",
    "exp": "static double hera_exp(double x) {\n"
           "  return x < -746.0 ? 0.0 : (exp)(x);\n}\n",
}
_CALL = r"(?<==){name}\("  # the call of a direct libm function in CasADi's statements
_INCLUDE = "#include <math.h>\n"
# what the rewrite is made of keys the libraries
_REWRITE_KEY = repr((_HELPERS, _CALLS, _CALL, _INCLUDE))


def fast_helpers(src):
    """``src`` (CasADi's C code) with its hypot and log1p helpers replaced by the ones of
    :data:`_HELPERS` and its calls of tanh and exp by :data:`_CALLS`' wrappers (the same
    results, faster in the limiters' ranges); a helper written in another form (another
    CasADi version) is left as it is, and rewritten code is not rewritten again."""
    for plain, fast in _HELPERS.values():
        src = src.replace(plain, fast)
    for name, wrapper in _CALLS.items():
        call = re.compile(_CALL.format(name=name))
        if _INCLUDE in src and wrapper not in src and call.search(src):
            src = call.sub(f"hera_{name}(", src)
            src = src.replace(_INCLUDE, _INCLUDE + "\n" + wrapper, 1)
    return src


def _build_libraries(libraries, folder, cc):
    """Compile ``{library path: ({unit file name: functions or C text}, link arguments,
    {unit file name: its flags, where not JIT_FLAGS})}`` in :data:`LANES` lanes (the
    machine's two cores): each unit is handed to the next free lane as soon as its source
    is written, so the first units compile while the later ones are made and generated, and
    a lane that finishes early takes the next unit; then each library is linked and renamed
    into place (whole or not at all). Every compiler and linker runs in one
    :class:`~hera_sym.core.cbuild.CompilerGroup`: an error or an interrupt cancels the units
    not started and stops the running compilers before the build's folder goes, and a
    process killed outright takes them with it: no compiler outlives the build. A failed
    compile or link raises its CalledProcessError with ``library``, the path of the library
    it was for."""
    folder.mkdir(parents=True, exist_ok=True)
    _sweep(folder)
    # (a sweep may take the folder once its lock is let go: its removal may find it gone)
    with tempfile.TemporaryDirectory(dir=folder, prefix=_BUILD_PREFIX,
                                     ignore_cleanup_errors=True) as tmp, \
            _held(Path(tmp) / _BUILD_LOCK), CompilerGroup() as group:
        lanes = _Lanes(group)
        objs = {}
        try:
            for lib, (units, _, flags_of) in libraries.items():
                for name, funs in (units.items() if isinstance(units, dict) else units):
                    src = Path(tmp) / name
                    src.write_text(_c_source(funs, name))
                    obj = src.with_suffix(".o")
                    objs.setdefault(lib, []).append(str(obj))
                    flags = flags_of.get(name, JIT_FLAGS)
                    lanes.compile([*cc, *flags, "-fPIC", "-c", str(src), "-o", str(obj)])
            lanes.wait()  # a failed compile raises CalledProcessError with its output
        except subprocess.CalledProcessError as err:
            err.library = next((lib for lib, lib_objs in objs.items()
                                if any(o in err.cmd for o in lib_objs)), None)
            raise
        finally:
            lanes.stop()
        for lib, lib_objs in objs.items():
            so = Path(tmp) / lib.name
            cmd = [*cc, "-shared", *lib_objs, "-o", str(so), "-lm", *libraries[lib][1]]
            try:
                proc = group.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
                out = proc.communicate()[0]
            except BaseException:
                group.kill()
                raise
            if proc.returncode:
                err = subprocess.CalledProcessError(proc.returncode, cmd, out)
                err.library = lib
                raise err
            os.replace(so, lib)


# a build's folder in the cache (then tempfile's letters), and the lock its build holds
_BUILD_PREFIX = "build-"
_BUILD_LOCK = ".lock"


@contextmanager
def _held(path):
    """Hold an exclusive lock on the file ``path`` (made) while the block runs; the kernel
    lets it go when this process ends, however it ends."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _sweep(folder):
    """Remove the build folders in ``folder`` that processes killed outright left behind (a
    build's sources and objects; its compilers ended with it): those whose lock no process
    holds. A build holds its folder's lock while it runs, on this host or another that
    shares the cache; a folder that has no lock yet is left alone."""
    for path in folder.glob(f"{_BUILD_PREFIX}*"):
        try:
            fd = os.open(path / _BUILD_LOCK, os.O_RDWR)
        except OSError:  # no lock (yet), or gone meanwhile
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held: a build runs there
            pass
        else:  # nobody's: litter
            shutil.rmtree(path, ignore_errors=True)
        finally:
            os.close(fd)


class _Lanes:
    """:data:`LANES` compiles at a time on a thread pool, each compiler a process of the
    build's :class:`~hera_sym.core.cbuild.CompilerGroup` this object knows, so that
    :meth:`stop` can end them."""

    def __init__(self, group):
        self._group = group
        self._pool = ThreadPoolExecutor(LANES, thread_name_prefix="hera-cc")
        self._jobs, self._procs, self._lock, self._stopping = [], [], threading.Lock(), False

    def compile(self, cmd):
        self._jobs.append(self._pool.submit(self._run, cmd))

    def _run(self, cmd):
        with self._lock:
            if self._stopping:
                return
            proc = self._group.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            self._procs.append(proc)
        out = proc.communicate()[0]
        if proc.returncode and not self._stopping:
            raise subprocess.CalledProcessError(proc.returncode, cmd, out)

    def wait(self):
        for job in self._jobs:
            job.result()

    def stop(self):
        """Cancel the compiles not started, end the running ones (the whole group: killing a
        driver alone left its cc1 running) and wait for the lanes (at once when every
        compile has finished)."""
        with self._lock:
            self._stopping = True
            running = [p for p in self._procs if p.poll() is None]
        if running:
            self._group.kill()
        self._pool.shutdown(wait=True, cancel_futures=True)
        for proc in running:
            proc.wait()
