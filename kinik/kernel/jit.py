"""The kernel's one decorator: numba's njit, with its disk cache wherever numba can keep one.

Numba keeps compiled code beside the source (kinik/kernel/__pycache__) or in its user-wide cache
(NUMBA_CACHE_DIR, else ~/.cache); where neither is writable (a read-only install, a user without a
home), `njit(cache=True)` raises at import. kinik then compiles in memory, saying so once.
"""

from __future__ import annotations

import warnings

from numba import njit

__all__ = ["kernel_jit"]

_warned = []  # (one warning a process)


def kernel_jit(**options):
    """njit(cache=True, **options), or njit(cache=False, **options) where numba finds no cache location."""
    def decorate(f):
        try:
            return njit(cache=True, **options)(f)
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
