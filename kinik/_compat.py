"""Deprecated spellings that keep working for one release, with a DeprecationWarning.

    @keyword_only("method", "residual", "tol")      # the options that used to be positional, in their old order
    def solve(robot, target, q0=None, *, method="levenberg-marquardt", residual=None, tol=1e-6): ...

    solve(robot, T, None, "newton")   # works, warns: pass method= by keyword
"""

from __future__ import annotations

import functools
import importlib
import inspect
import sys
import types
import warnings
from typing import Callable, TypeVar

__all__ = ["keyword_only", "warn_deprecated", "moved_module", "DEPRECATED_IN", "REMOVED_IN"]

#: the release that deprecates the old spellings (this one, kinik.__version__'s major.minor) and the one that drops them
DEPRECATED_IN, REMOVED_IN = "0.2", "0.3"

F = TypeVar("F", bound=Callable)


def warn_deprecated(message: str, stacklevel: int = 3) -> None:
    """A DeprecationWarning pointing at the caller's caller (the user's line, from a kinik function)."""
    warnings.warn(f"{message} (deprecated in kinik {DEPRECATED_IN}, removed in {REMOVED_IN})", DeprecationWarning,
                  stacklevel=stacklevel)


def keyword_only(*was_positional: str, stacklevel: int = 3) -> Callable[[F], F]:
    """Make the keyword-only options `was_positional` (named in their old positional order) still accept a
    positional value, with a DeprecationWarning naming them (at the line `stacklevel` - 1 frames above the
    function's: its caller's by default).

    The decorated function keeps its signature (`inspect.signature` shows the keyword-only parameters); a call
    that passes no extra positional argument costs one tuple-length test.
    """

    def decorate(f: F) -> F:
        params = inspect.signature(f).parameters
        n = sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params.values())
        for name in was_positional:
            if name not in params or params[name].kind is not inspect.Parameter.KEYWORD_ONLY:
                raise TypeError(f"{f.__qualname__}: {name!r} is not a keyword-only parameter")
        shown = ", ".join(p.name for p in list(params.values())[:n])

        @functools.wraps(f)
        def wrapper(*args, **kwargs):
            if len(args) <= n:  # (the usual call)
                return f(*args, **kwargs)
            extra = args[n:]
            if len(extra) > len(was_positional):
                raise TypeError(f"{f.__qualname__}() takes at most {n + len(was_positional)} positional arguments "
                                f"({shown}, then {', '.join(was_positional)}), got {len(args)}")
            names = was_positional[:len(extra)]
            twice = [name for name in names if name in kwargs]
            if twice:
                raise TypeError(f"{f.__qualname__}() got multiple values for argument {twice[0]!r}")
            warn_deprecated(f"{f.__qualname__}(): passing {', '.join(names)} by position; write "
                            f"{', '.join(name + '=...' for name in names)}: every option after {shown} is "
                            "keyword-only", stacklevel=stacklevel)
            kwargs.update(zip(names, extra))
            return f(*args[:n], **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate


class _MovedModule(types.ModuleType):
    """A module that moved: every attribute is read from its new home, with a DeprecationWarning."""

    def __init__(self, name: str, new: str):
        super().__init__(name, f"Deprecated: the module {new} (named {name} until kinik 0.1).")
        self._kinik_new = new

    def __getattr__(self, attr: str):
        if attr.startswith("__"):  # (probes by import machinery and tools: no warning)
            raise AttributeError(attr)
        value = getattr(importlib.import_module(self._kinik_new), attr)
        warn_deprecated(f"the module {self.__name__} is {self._kinik_new} now; import {attr} from there")
        return value

    def __dir__(self):
        return dir(importlib.import_module(self._kinik_new))


def moved_module(old: str, new: str) -> None:
    """Make `from <old> import name` read `name` from the module `new`, with a DeprecationWarning.

    The stand-in is put in `sys.modules` only, so that the parent package's attribute of the same name (a
    function, say) is not replaced by a module when it is imported.
    """
    sys.modules.setdefault(old, _MovedModule(old, new))
