"""The kernel's one decorator: numba's njit, with its disk cache wherever numba can keep one.

Numba keeps compiled code beside the source (kinik/kernel/__pycache__) or in its user-wide cache
(NUMBA_CACHE_DIR, else ~/.cache); where neither is writable (a read-only install, a user without a
home), `njit(cache=True)` raises at import. kinik then compiles in memory, saying so once. A cache
entry numba cannot read (`call_or_recompile`) is discarded and compiled again. Every data file kinik's
functions write carries the sha256 of its content (`_CheckedCacheFile`): a file altered on disk (a flipped
byte in its machine code would crash the process when run, not raise) is refused before it is loaded, as
if missing (numba then compiles the function again and rewrites the file), with one warning. Each entry
is stamped with a digest of the kernel's sources too: numba's own stamp is the function's file's alone.
"""

from __future__ import annotations

import hashlib
import pickle
import sys
import warnings
from pathlib import Path

from numba import config as numba_config, njit, typeof
from numba.core.caching import IndexDataCacheFile

__all__ = ["kernel_jit", "call_or_recompile", "direct_call", "discard_caches", "CacheDigestError"]

_warned = []  # (one warning a process)
_digest_warned = []  # (likewise)


class CacheDigestError(OSError):
    """A kernel's numba cache data file does not match the digest it was written with (an OSError: numba
    then takes the entry as missing, compiles the function again and writes the file afresh)."""


#: what begins each data file kinik's functions write: a format mark, then the sha256 of the rest
_MARK = b"kinik-nbc-sha256:"


class _CheckedCacheFile(IndexDataCacheFile):
    """numba's cache files, each data file written as _MARK + sha256(pickle) + pickle and checked so when read."""

    def _save_data(self, name, data):
        blob = self._dump(data)
        with self._open_for_write(self._data_path(name)) as f:
            f.write(_MARK + hashlib.sha256(blob).digest() + blob)

    def _load_data(self, name):
        path = self._data_path(name)
        with open(path, "rb") as f:
            raw = f.read()
        start = len(_MARK) + 32
        if not raw.startswith(_MARK) or hashlib.sha256(raw[start:]).digest() != raw[len(_MARK):start]:
            if not _digest_warned:
                _digest_warned.append(True)
                warnings.warn(f"kinik: numba's cache file {path} does not match its digest (altered, truncated or "
                              "written by another version); compiling again", RuntimeWarning, stacklevel=2)
            raise CacheDigestError(f"{path} does not match its digest")
        return pickle.loads(raw[start:])


def _kernel_digest() -> str:
    """The sha256 of every source file of the kernel: part of each cache entry's stamp, because numba keys a
    function's entry on its own file only, so that an entry compiled with an older version of a function it
    calls (in another file) would otherwise be loaded as fresh."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


_DIGEST = _kernel_digest()


def _checked(dispatcher):
    """The dispatcher, its disk cache reading and writing checked data files (where numba's is as expected),
    its entries stamped with the kernel's sources (`_kernel_digest`) as well as its own file's."""
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if type(cache_file) is IndexDataCacheFile:
        cache_file.__class__ = _CheckedCacheFile
        cache_file._source_stamp = (cache_file._source_stamp, _DIGEST)
    return dispatcher


def kernel_jit(**options):
    """njit(cache=True, **options), or njit(cache=False, **options) where numba finds no cache location."""
    def decorate(f):
        try:
            return _checked(njit(cache=True, **options)(f))
        except RuntimeError as err:  # numba: "cannot cache function ...: no locator available for file ..."
            if "no locator available" not in str(err):
                raise
            if not _warned:
                _warned.append(True)
                warnings.warn("kinik: numba finds no writable cache folder (the package folder is read-only and "
                              "there is no usable home), so the IK kernels compile in memory in every process; "
                              "set NUMBA_CACHE_DIR to a writable folder to keep them", RuntimeWarning, stacklevel=3)
            return njit(cache=False, **options)(f)
    return decorate


def call_or_recompile(dispatcher, *args):
    """dispatcher(*args), where a corrupt or foreign entry in numba's disk cache (a truncated or altered
    index or data file) does not stop kinik: the kernel's cache entries are then discarded, with one
    warning, and the call compiles afresh. Errors of another kind are raised as they are."""
    try:
        return dispatcher(*args)
    except Exception as err:  # (what unpickling, reading or loading a bad cache file raises varies)
        if not _from_numba_cache(err):
            raise
        warnings.warn(f"kinik: numba's disk cache for the IK kernels could not be read ({type(err).__name__}: "
                      f"{err}); discarding it and compiling again", RuntimeWarning, stacklevel=2)
        discard_caches(dispatcher)
        return dispatcher(*args)


def _from_numba_cache(err: BaseException) -> bool:
    """Whether err was raised while numba read its disk cache (its caching or serialisation code)."""
    tb = err.__traceback__
    while tb is not None:
        name = tb.tb_frame.f_code.co_filename.replace("\\", "/")
        if name.endswith(("numba/core/caching.py", "numba/core/serialize.py")) or "/llvmlite/" in name:
            return True
        tb = tb.tb_next
    return False


def discard_caches(*others) -> None:
    """Forget numba's disk cache of every kernel function, and of the dispatchers `others` (one of kinik's
    benchmarks, say, compiled on the kernel's records): its index is removed (so the next compile writes a
    fresh one), or, where it cannot be, the function stops using the disk cache."""
    from numba.core.caching import NullCache
    from numba.core.registry import CPUDispatcher

    package = __name__.rpartition(".")[0]
    found = list(others)
    for name, module in list(sys.modules.items()):
        if name.startswith(package + ".") and module is not None:
            found += [value for value in list(vars(module).values()) if isinstance(value, CPUDispatcher)]
    for value in found:
        if getattr(value, "_cache", None) is not None:
            try:
                value._cache.flush()
            except OSError:
                value._cache = NullCache()


def direct_call(dispatcher, example: tuple):
    """The numba function `dispatcher` compiled for the types of the `example` arguments, as a callable that
    skips numba's type dispatch (which types every argument at every call). Arguments must then have
    exactly the example's types (array dtypes, dimensions, layouts; namedtuples of them): it does not
    check them. Where numba's JIT is disabled, or its dispatcher lacks what this reads (another numba
    version), the dispatcher itself: the same answers, with the type checks."""
    if numba_config.DISABLE_JIT or not hasattr(dispatcher, "overloads"):  # (not numba's: the function itself)
        return dispatcher
    call_or_recompile(dispatcher, *example)  # (compiled, or loaded from numba's cache, once)
    try:
        return dispatcher.overloads[tuple(typeof(a) for a in example)].entry_point
    except (AttributeError, KeyError, TypeError):
        return dispatcher
