"""Argument checks shared by `solve`, `solve_many` and `reachability`: a wrong type or value is an
InvalidInputError naming the argument, the usual types checked first and cheaply."""

from __future__ import annotations

import math
import numbers
import os
import zipfile
from pathlib import Path
from types import MappingProxyType

import numpy as np

from .errors import InvalidInputError, UnknownNameError
from .kernel.jit import call_or_recompile
from .kernel.targets import ROTATION_TOL, rigid_transform

__all__ = ["DEFAULT_MAX_ITER", "MAX_COUNT", "is_int", "holds_bool", "refuse_bool", "positive_real", "count",
           "solve_options", "checked_transform", "transform_error", "check_margin", "collisions_asked",
           "read_npz"]

#: the most iterations or restarts a solve takes: a larger count means the same (no solve gets near it) and is
#: taken as this one, which the compiled kernel's int64 arithmetic holds with room to spare
MAX_COUNT = 2**62


def is_int(x) -> bool:
    if type(x) is int:  # (the usual case first: the abstract-class checks below are slow)
        return True
    return isinstance(x, (numbers.Integral, np.integer)) and not isinstance(x, (bool, np.bool_))


def holds_bool(x) -> bool:
    """True if x is a bool (Python's or numpy's), a bool array, or a list, tuple or object array holding one
    at any depth: numpy would read it as 0 or 1 without a word."""
    if isinstance(x, (bool, np.bool_)):
        return True
    if isinstance(x, np.ndarray):
        return x.dtype == np.bool_ or (x.dtype == object and any(holds_bool(e) for e in x.flat))
    if isinstance(x, (list, tuple)):
        for e in x:
            t = type(e)
            if t is not float and t is not int and holds_bool(e):  # (plain numbers, the usual case, passed quickly)
                return True
    return False


def refuse_bool(x, name: str, expected: str) -> None:
    """InvalidInputError if x holds a bool (`holds_bool`) where `expected` (e.g. "6 numbers (rad or m)") is."""
    if holds_bool(x):
        shown = repr(x) if len(repr(x)) <= 120 else repr(x)[:117] + "..."
        raise InvalidInputError(f"{name} must be {expected}; got a bool ({shown}): True and False are not numbers "
                                "here")


def positive_real(x, name: str, hint: str) -> float:
    """x as a float, if it is a finite real number > 0 (np.float32 included; bool, NaN, inf refused)."""
    if type(x) is float and 0.0 < x < math.inf:  # (the usual case, checked cheaply)
        return x
    refuse_bool(x, name, f"a positive number ({hint})")
    if not isinstance(x, (numbers.Real, np.floating, np.integer)):
        raise InvalidInputError(f"{name} must be a positive number ({hint}), got {x!r}")
    x = float(x)
    if not (x > 0 and math.isfinite(x)):
        raise InvalidInputError(f"{name} must be a positive finite number ({hint}), got {x!r}")
    return x


def count(x, name: str, least: int) -> int:
    """x as an int >= least (at most MAX_COUNT: a larger one is taken as MAX_COUNT)."""
    refuse_bool(x, name, f"an integer >= {least}")
    if not is_int(x) or x < least:
        raise InvalidInputError(f"{name} must be an integer >= {least}, got {x!r}")
    return min(int(x), MAX_COUNT)


#: max_iter=None means, per method: 100 iterations a start; 500 for newton-raphson (the papers' method, slower)
DEFAULT_MAX_ITER = MappingProxyType({"levenberg-marquardt": 100, "gauss-newton": 100, "newton": 100,
                                     "newton-raphson": 500})


#: the methods' short names elsewhere (the Robotics Toolbox's ik_LM, ik_GN, ik_NR), for the message that refuses them
_ABBREVIATIONS = MappingProxyType({"lm": "levenberg-marquardt", "gn": "gauss-newton", "nr": "newton-raphson"})


def solve_options(method: str, methods, tol, max_iter, restarts, timeout, rng) -> tuple[float, int, int, float | None]:
    """(tol, max_iter, restarts, timeout) checked as `solve` and `solve_many` take them; max_iter None is the
    method's default (100; 500 for newton-raphson)."""
    if method not in methods:
        full = _ABBREVIATIONS.get(method.lower()) if isinstance(method, str) else None
        raise UnknownNameError("method", method, methods, "" if full is None else f"{method!r} is {full!r} in kinik")
    if not (type(tol) is float and 0.0 < tol < math.inf):  # (the usual case checked without a call)
        tol = positive_real(tol, "tol", "e.g. tol=1e-6")
    max_iter = DEFAULT_MAX_ITER[method] if max_iter is None else count(max_iter, "max_iter", 1)
    if not (type(restarts) is int and 0 <= restarts <= MAX_COUNT):  # (the usual case checked without a call)
        restarts = count(restarts, "restarts", 0)
    if timeout is not None:
        timeout = positive_real(timeout, "timeout", "in seconds, e.g. timeout=0.005, or None for no bound")
    if rng is not None:
        refuse_bool(rng, "rng", "an int seed or a numpy.random.Generator")
    if rng is not None and not isinstance(rng, np.random.Generator) and not is_int(rng):
        raise InvalidInputError(f"rng must be an int seed or a numpy.random.Generator, got {type(rng).__name__}")
    return tol, max_iter, restarts, timeout


def checked_transform(arr: np.ndarray, what: str = "target") -> np.ndarray:
    """A 4x4 float array as a rigid transform, its rotation made orthonormal; InvalidInputError naming `what`
    if it is not one (NaN, a last row other than 0 0 0 1, a 3x3 block that is no rotation)."""
    out = np.empty((4, 4))
    # (C-contiguous float64: one compiled version, whatever the caller's layout)
    code = call_or_recompile(rigid_transform, np.ascontiguousarray(arr, dtype=np.float64), out)
    if code:
        raise transform_error(code, arr, what)
    return out


def transform_error(code: int, A: np.ndarray, what: str) -> InvalidInputError:
    """The error for a 4x4 `what` that `kernel.targets.rigid_transform` refused with `code` (1, 2 or 3)."""
    if code == 1:
        return InvalidInputError(f"{what} has NaN or inf entries: {A.tolist()}")
    if code == 2:
        return InvalidInputError(f"{what} is not a homogeneous transform: its last row must be 0 0 0 1, got "
                                 f"{A[3].tolist()}")
    R = A[:3, :3]
    return InvalidInputError(
        f"{what} is not a homogeneous transform: its 3x3 block is not a rotation (max |R R^T - I| = "
        f"{float(np.abs(R @ R.T - np.eye(3)).max()):.3g}, tolerance {ROTATION_TOL:g}; det R = {np.linalg.det(R):.6g}). "
        "Build it with pinocchio.SE3 or from a quaternion or rpy angles rather than rounded numbers")


def check_margin(margin) -> float:
    """A collision margin (m) as a float: a finite number >= 0."""
    if type(margin) is float and 0.0 <= margin < math.inf:
        return margin
    if holds_bool(margin) or not isinstance(margin, (numbers.Real, np.floating, np.integer)) \
            or not 0.0 <= float(margin) < math.inf:
        raise InvalidInputError(f"margin must be a distance >= 0 (m), e.g. margin=0.01; got {margin!r}")
    return float(margin)


def collisions_asked(scene, self_collision, margin) -> bool:
    """Whether a call asks for collision checks: a scene, self_collision, or a margin other than 0 (m; one
    that is no distance is refused here, saying so)."""
    return scene is not None or self_collision is not False or check_margin(margin) != 0.0


def read_npz(path: str | os.PathLike, what: str, keys, optional=()) -> dict[str, np.ndarray]:
    """The arrays `keys` (and those of `optional` the file has) of the .npz file `path` that `what`.save wrote;
    InvalidInputError saying which: no such file, not an .npz archive of arrays, or one without a key."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"no such file {str(path)!r} (a {what} file is written by {what}.save)")
    if not zipfile.is_zipfile(path):  # (np.load would read other bytes as a pickle, or as an .npy array)
        raise InvalidInputError(f"{str(path)!r} is not a {what} file: not an .npz archive ({what}.save writes them)")
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = [k for k in keys if k not in f.files]
            if not missing:
                return {k: f[k] for k in (*keys, *(k for k in optional if k in f.files))}
    except (OSError, ValueError, zipfile.BadZipFile) as err:  # (a damaged archive, an array of objects)
        raise InvalidInputError(f"{str(path)!r} is not a {what} file ({what}.save writes them): {err}") from None
    raise InvalidInputError(f"{str(path)!r} is not a {what} file: it has no {missing[0]!r} array ({what}.save "
                            "writes every one)")
