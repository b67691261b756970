"""Make the README's pictures in docs/: the viewer's paper scene (headless Chromium), and the
convergence plots of `kinik paper` (matplotlib).

    python docs/make_pictures.py

Needs the plot and viewer extras and Debian's chromium (apt-get install chromium); Chromium
renders meshcat's WebGL in software (SwiftShader), an exported page over file:// every time.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import kinik
from kinik import paper
from kinik.viewer import Viewer, paper_scene

DOCS = Path(__file__).resolve().parent


def screenshot(html: Path, png: Path, size: tuple[int, int] = (1200, 800)) -> None:
    """Headless Chromium's screenshot of a file:// page, offline, WebGL through SwiftShader."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
             "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
             "--virtual-time-budget=10000", "--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=127.0.0.1:9",
             f"--screenshot={png}", html.resolve().as_uri()],
            capture_output=True, timeout=300, check=True,
        )


def main() -> None:
    runs = paper.run()
    # the viewer: every method's unconstrained path, the arm at Gauss-Newton's last iterate
    free_runs = [r for r in runs if not r.plane]
    robot = kinik.load("kinova_j2n6s300")
    with tempfile.TemporaryDirectory() as tmp:
        v = Viewer(robot, serve=False)
        paper_scene(v, free_runs, paper.Q0, paper.TARGET)  # the markers, the paths, the camera's direction
        gn = next(r for r in free_runs if r.method == "gauss-newton")
        # a still (an animation would make Chromium render every frame in software): the arm at
        # Gauss-Newton's answer, the default camera framing it with the markers and the paths
        screenshot(v.save_html(Path(tmp) / "paper.html", q_path=[gn.result.q]), DOCS / "viewer_paper.png")
    out = Path(tempfile.mkdtemp())
    for f in paper.plot(runs, out):
        if f.name in ("residuals.png", "convergence_order.png"):
            shutil.copy(f, DOCS / f.name)
    shutil.rmtree(out)
    print("wrote", ", ".join(str(DOCS / n) for n in ("viewer_paper.png", "residuals.png", "convergence_order.png")))


if __name__ == "__main__":
    main()
