"""Where robot descriptions find their meshes: example-robot-data's share folder, a URDF's own folders."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from .errors import RobotFileNotFoundError

__all__ = ["erd_share_dir", "default_package_dirs"]


def erd_share_dir() -> Path:
    """example-robot-data's share folder (the `package_dirs` entry that resolves `package://example-robot-data/...`)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise RobotFileNotFoundError("example-robot-data is not installed: pip install example-robot-data") from None
    share = Path(dist.locate_file("cmeel.prefix/share"))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotFileNotFoundError(f"example-robot-data's robots are not under {share}; reinstall example-robot-data")
    return share


def default_package_dirs(path: Path) -> list[str]:
    """Where a URDF's `package://` meshes are looked for by default: its folder and three above, and
    example-robot-data's share folder."""
    dirs = [str(p) for p in list(path.resolve().parents)[:4]]
    try:
        dirs.append(str(erd_share_dir()))
    except RobotFileNotFoundError:
        pass
    return dirs
