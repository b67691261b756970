"""urdfdom's messages: Pinocchio's URDF parser prints its reasons on fd 2 (C++), not in the exception it
raises; they are caught and put into kinik's error."""

from __future__ import annotations

import ctypes
import os
import sys
import tempfile
import threading
from typing import Callable, TypeVar

from .errors import URDFError

__all__ = ["with_urdfdom_messages"]


# Pinocchio's URDF parser (urdfdom) writes the reason a file is refused to the C-level
# stderr (file descriptor 2) and raises only "does not contain a valid URDF model".
# with_urdfdom_messages points fd 2 at a temporary file during the parse and puts what
# was written there into the error. The lock keeps two threads from swapping fd 2
# at once; output other threads write to fd 2 during a parse lands in the file too
# (and is written back to stderr when the parse succeeds).
_STDERR_LOCK = threading.Lock()
_libc = ctypes.CDLL(None) if os.name == "posix" else None

T = TypeVar("T")


def with_urdfdom_messages(build: Callable[[], T], where: str, error=URDFError) -> T:
    """build() with fd 2 captured; a refused URDF raises `error` (URDFError) with urdfdom's own messages."""
    with _STDERR_LOCK:
        sys.stderr.flush()
        saved = os.dup(2)
        with tempfile.TemporaryFile() as captured:
            os.dup2(captured.fileno(), 2)
            try:
                try:
                    result, failure = build(), None
                except (ValueError, RuntimeError) as err:
                    result, failure = None, err
                if _libc is not None:
                    _libc.fflush(None)  # C stdio buffers to the file before fd 2 goes back
            finally:
                os.dup2(saved, 2)
                os.close(saved)
            captured.seek(0)
            messages = captured.read().decode("utf-8", errors="replace")
    if failure is None:
        if messages:  # warnings of a successful parse still reach the user
            sys.stderr.write(messages)
            sys.stderr.flush()
        return result
    reasons = _urdfdom_reasons(messages) or str(failure).splitlines()[0]
    raise error(f"{where} is not a valid robot description: {reasons}")


def _urdfdom_reasons(messages: str) -> str:
    """urdfdom's 'Error:   reason\n   at line N in file.cpp' blocks -> 'reason; reason'."""
    reasons = []
    for line in messages.splitlines():
        line = line.strip()
        if not line or (line.startswith("at line ") and ".cpp" in line):
            continue
        line = line.removeprefix("Error:").strip()
        if line and line not in reasons and line != "joint xml is not initialized correctly":
            reasons.append(line)
    return "; ".join(reasons)
