"""kinik's exceptions: one base class, subclasses that also match the builtin a user expects.

    try:
        robot = kinik.load("pandaa")
    except kinik.KinikError as err:   # or KeyError: UnknownNameError is both
        print(err)                     # says what was wrong and lists the valid names
"""

from __future__ import annotations

import difflib
import functools
import inspect
from typing import Callable, Iterable, TypeVar

__all__ = [
    "KinikError",
    "InvalidInputError",
    "UnknownNameError",
    "UnknownOptionError",
    "DHError",
    "URDFError",
    "RobotFileNotFoundError",
    "OutputPathError",
    "LockError",
    "ConstraintError",
    "KernelError",
    "SeedTableError",
    "BatchError",
    "SceneError",
    "CollisionError",
    "known_options",
]

F = TypeVar("F", bound=Callable)


class KinikError(Exception):
    """Base class of every error kinik raises on purpose."""


class InvalidInputError(KinikError, ValueError):
    """An argument has the wrong shape, type or value (q of the wrong size, NaN, ...)."""


class UnknownNameError(KinikError, KeyError):
    """A robot, frame, joint, method or residual name that does not exist.

    The message lists the valid names.
    """

    def __init__(self, kind: str, name: object, valid: Iterable[str], hint: str = ""):
        valid = list(valid)
        shown = ", ".join(repr(v) for v in valid[:40]) or "none"
        if len(valid) > 40:
            shown += f", ... ({len(valid)} in all)"
        plural = kind if kind.endswith("s") else f"{kind}s"  # ("axes" stays "axes")
        near = _nearest_name(name, valid)
        meant = "" if near is None else f" (did you mean {near!r}?)"
        message = f"unknown {kind} {name!r}{meant}; valid {plural}: {shown}"
        if hint:
            message += f"; {hint}"
        super().__init__(message)
        self.kind, self.name, self.valid = kind, name, valid

    def __str__(self) -> str:  # KeyError would print the message in quotes
        return str(self.args[0])


class UnknownOptionError(UnknownNameError, TypeError):
    """A keyword argument a function does not take (a TypeError too, as Python raises for one)."""


def known_options(what: str) -> Callable[[F], F]:
    """Make a function refuse a keyword argument it does not take with UnknownOptionError (`what` names its
    options, e.g. "kinik.solve_many option"; the message lists them and the nearest), not Python's bare
    TypeError. A call with known keywords costs one set comparison."""

    def decorate(f: F) -> F:
        params = inspect.signature(f).parameters
        if any(p.kind is p.VAR_KEYWORD for p in params.values()):
            raise TypeError(f"known_options: {f.__qualname__} takes **kwargs, which it passes on: check them there")
        names = frozenset(n for n, p in params.items()
                          if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and n != "self")

        @functools.wraps(f)
        def wrapper(*args, **kwargs):
            if kwargs.keys() <= names:
                return f(*args, **kwargs)
            raise UnknownOptionError(what, min(kwargs.keys() - names), sorted(names))

        return wrapper  # type: ignore[return-value]

    return decorate


def _nearest_name(name: object, valid: list) -> str | None:
    """The valid name `name` was most likely meant to be: the same but for case, else difflib's closest
    (None where none is close)."""
    if not isinstance(name, str):
        return None
    names = [v for v in valid if isinstance(v, str)]
    same = [v for v in names if v.lower() == name.lower()]
    if same:
        return same[0]
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.75)
    return close[0] if close else None


class DHError(KinikError, ValueError):
    """A Denavit-Hartenberg table or file is malformed (missing field, bad value, ...)."""


class URDFError(KinikError, ValueError):
    """A URDF file or string is not XML, or is not a valid robot description."""


class RobotFileNotFoundError(KinikError, FileNotFoundError):
    """A robot description file (URDF, DH table) does not exist."""


class OutputPathError(KinikError, OSError):
    """An output file or folder cannot be written (a folder where a file is wanted, no such parent, no permission)."""


class LockError(KinikError, ValueError):
    """Joints cannot be locked as asked (unknown joint, value outside limits, ...)."""


class ConstraintError(KinikError, ValueError):
    """A constraint is malformed (wrong shape, unknown frame, ...)."""


class KernelError(KinikError):
    """The compiled kernel cannot take a model (a joint kind it lacks), or disagrees with Pinocchio on it."""


class SeedTableError(KinikError, ValueError):
    """A seed-table file (`kinik.seeds.SeedTable.load`, the disk cache) is not one kinik wrote, or not for this robot."""


class BatchError(KinikError, RuntimeError):
    """`solve_many` lost chunks of its targets: their worker died, and so did the one retry (or there was no
    executor to retry on).

    Attributes:
        partial: a `kinik.BatchResult` of every row: the finished ones as solved, the lost ones success=False
            with q and errors NaN and status `kinik.batch.LOST`.
        lost: [(first, end), ...] the lost chunks' row ranges (end exclusive).
        done: (N,) bool, the rows that were finished.
    """

    def __init__(self, message: str, *, partial=None, lost: Iterable[tuple[int, int]] = (), done=None):
        super().__init__(message)
        self.partial, self.lost, self.done = partial, list(lost), done


class SceneError(KinikError, ValueError):
    """An obstacle or a scene is malformed (a negative size, a pose that is not rigid, a missing mesh, ...)."""


class CollisionError(KinikError, ValueError):
    """A collision query cannot be made: the robot has no collision geometry, an SRDF names unknown links, ..."""
