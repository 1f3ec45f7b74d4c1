"""Expensive CasADi objects built once: a cache owned by the function that builds them.

:func:`built_once` keeps, for each builder, the objects it made from its arguments (an
aircraft, a variant, folders, options), however the arguments are passed, in a bounded
least-recently-used store of its own. The objects a builder makes live in its module, not in
the object they were built from: an ``Aircraft`` carries no closed loop, simulator or
solver of the layers above it.
"""

from __future__ import annotations

import functools
import inspect
import os
import threading
from collections import OrderedDict

MAXSIZE = 32  # objects kept per builder (least recently used ones are dropped first)


def _frozen(value):
    if isinstance(value, os.PathLike):  # a folder given as Path or as str is the same folder
        return os.fspath(value)
    if isinstance(value, dict):
        return tuple(sorted((k, _frozen(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_frozen(v) for v in value)
    return value


def built_once(fn=None, *, maxsize=MAXSIZE):
    """Decorator: ``fn(*args)`` is built once per distinct arguments (defaults applied, dicts
    and lists compared by value, a path as the same string, other objects by identity or
    their own hash) and the result reused; arguments that cannot be hashed (an array) are
    built each time, uncached. Two threads asking for the same new object at once may both
    build it (the first one stored wins). ``fn.cache_clear()`` forgets them."""
    if fn is None:
        return functools.partial(built_once, maxsize=maxsize)
    sig = inspect.signature(fn)
    store, lock = OrderedDict(), threading.RLock()
    # the arguments as passed -> their key: binding them to the signature costs tens of
    # microseconds, a dictionary lookup well under one (a trim looks up three builders)
    keys = {}

    def key_of(args, kwargs):
        bound = sig.bind(*args, **kwargs)
        bound.apply_defaults()
        return tuple(_frozen(v) for v in bound.arguments.values())

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            raw = (args, tuple(kwargs.items()))
            key = keys.get(raw)
        except TypeError:  # unhashable as passed (a dict, a list, an array)
            raw = key = None
        if key is None:
            key = key_of(args, kwargs)
            try:
                hash(key)
            except TypeError:  # an argument without a value identity (an array): not cached
                return fn(*args, **kwargs)
            if raw is not None:
                if len(keys) >= 4 * maxsize:
                    keys.clear()
                keys[raw] = key
        with lock:
            if key in store:
                store.move_to_end(key)
                return store[key]
        value = fn(*args, **kwargs)
        with lock:
            if key in store:  # another thread built it meanwhile: one object for everyone
                return store[key]
            store[key] = value
            while len(store) > maxsize:
                store.popitem(last=False)
        return value

    def cache_clear():
        store.clear()
        keys.clear()

    wrapper.cache_clear = cache_clear
    wrapper.cache_size = lambda: len(store)
    return wrapper
