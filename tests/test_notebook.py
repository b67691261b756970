"""examples/quickstart.ipynb runs top to bottom in a real Jupyter kernel (nbclient), and shows
its plot, the live viewer (an iframe on 127.0.0.1) and the self-contained snapshot."""

from __future__ import annotations

import html
import os
import re
import time
from pathlib import Path

import pytest

nbclient = pytest.importorskip("nbclient", reason="the test extra is not installed: pip install nbclient nbformat ipykernel")
nbformat = pytest.importorskip("nbformat")
pytest.importorskip("ipykernel")
pytest.importorskip("meshcat", reason="the viewer extra is not installed: pip install 'kinik[viewer]'")
pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"


def running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def outputs(cell) -> tuple[str, dict]:
    """A code cell's printed text and its rich outputs {mime type: data} (the last of each)."""
    text, rich = "", {}
    for out in cell.get("outputs", []):
        if out["output_type"] == "stream":
            text += out["text"]
        elif out["output_type"] in ("execute_result", "display_data"):
            rich.update(out["data"])
    return text, rich


def test_quickstart_notebook_runs_and_shows_the_viewer():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    client = nbclient.NotebookClient(nb, timeout=180, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}})
    client.execute(env=env)  # a kernel that imports this checkout's kinik; shut down when done
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.execution_count for c in code)  # every cell ran ...
    for c in code:  # ... without an error
        assert not [o for o in c.outputs if o["output_type"] == "error"], c.source
    printed = "".join(outputs(c)[0] for c in code)
    assert "converged" in printed and "to the projection" in printed
    plot = next(c for c in code if "plt.subplots" in c.source)
    assert "image/png" in outputs(plot)[1]
    # the live viewer: an iframe on its loopback page, whose server ended with the kernel
    live = next(c for c in code if c.source.rstrip().endswith("\nviewer"))
    text, rich = outputs(live)
    m = re.search(r"open (http://127\.0\.0\.1:\d+/static/) in a browser \(server pid (\d+)\)", text)
    assert m, text
    assert f'<iframe src="{m.group(1)}"' in rich["text/html"]
    deadline = time.monotonic() + 10
    while running(int(m.group(2))) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not running(int(m.group(2))), "the notebook's meshcat server outlived its kernel"
    # the snapshot: the whole scene inline, with the path's animation
    snap = next(c for c in code if "snapshot()" in c.source)
    page = re.search(r'<iframe srcdoc="([^"]*)"', outputs(snap)[1]["text/html"])
    assert page and "new MeshCat.Viewer" in html.unescape(page.group(1))
    assert "set_animation" in html.unescape(page.group(1)) or "animation" in html.unescape(page.group(1))
