"""The documentation (issue 27): every guide's and the README's Python runs, the site builds with warnings
as errors, every public name has a reference entry, headless Chromium renders the pages, and the prose
holds no run history."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import kinik

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
GUIDES = ["robots", "kinematics", "ik", "locking", "constraints", "batch", "reachability", "collisions", "viewer",
          "benchmark", "design"]
PAGES = [DOCS / f"{name}.md" for name in GUIDES] + [DOCS / "index.md", ROOT / "README.md"]
NO_RUN = "# doc: no-run"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def python_blocks(page: Path) -> list[str]:
    """The ```python blocks of a Markdown page, in order."""
    return re.findall(r"^```python\n(.*?)^```\s*$", page.read_text(encoding="utf-8"), flags=re.S | re.M)


def runnable(page: Path) -> str:
    """The page's Python blocks, concatenated (later blocks use earlier names), less those marked no-run."""
    return "\n".join(block for block in python_blocks(page) if not block.lstrip().startswith(NO_RUN))


def test_every_guide_has_code_that_runs_and_every_page_is_in_the_index():
    index = (DOCS / "index.md").read_text()
    for name in GUIDES:
        assert runnable(DOCS / f"{name}.md").strip(), f"docs/{name}.md has no Python block that runs"
        assert f"\n{name}\n" in index, f"docs/{name}.md is not in index.md's toctree"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_code_of_each_page_runs(page, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)  # (files a page writes land here)
    exec(compile(runnable(page), str(page), "exec"), {"__name__": "__docs__"})  # a page's asserts are its checks


def test_the_marked_blocks_are_the_ones_that_need_a_server_or_a_cluster():
    marked = [(p.name, b) for p in PAGES for b in python_blocks(p) if b.lstrip().startswith(NO_RUN)]
    assert marked, "no block is marked no-run"
    for name, block in marked:
        assert re.search(r"Executor|Client|Viewer\(robot\)|wait\(", block), (name, block)


# ---------------------------------------------------------------------------- the site


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    pytest.importorskip("sphinx", reason="the docs extra is not installed: pip install -e '.[docs]'")
    out = tmp_path_factory.mktemp("html")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-E", "-b", "html", str(DOCS),
                          str(out)], capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    return out


def test_the_site_builds_with_warnings_as_errors(site):
    for name in GUIDES + ["index", "api"]:
        assert (site / f"{name}.html").is_file(), name


def test_every_public_name_has_a_reference_entry(site):
    api = (site / "api.html").read_text(encoding="utf-8")
    for name in kinik.__all__:
        anchor = f'id="module-kinik.{name}"' if isinstance(getattr(kinik, name), type(kinik)) else f'id="kinik.{name}"'
        assert anchor in api, f"kinik.{name} has no entry in the API reference"
    assert 'id="kinik.Robot.fk"' in api and 'id="kinik.trajectory.line"' in api  # methods and module functions


def _chromium(*args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=127.0.0.1:9",
             "--virtual-time-budget=5000", *args],
            capture_output=True, text=True, timeout=120, check=True)


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium)")
def test_chromium_renders_the_index_and_a_guide(site, tmp_path):
    from PIL import Image

    pages = (("index.html", "kinik", 'href="api.html"'),
             ("ik.html", "Inverse kinematics", 'href="api.html#kinik.IKResult"'),
             ("api.html", "API reference", 'id="kinik.solve"'))
    runs = [("--dump-dom", (site / page).as_uri()) for page, _, _ in pages]
    runs += [("--window-size=1000,700", f"--screenshot={tmp_path / page}.png", (site / page).as_uri())
             for page, _, _ in pages]
    with ThreadPoolExecutor(3) as pool:  # (three browsers at once: a headless Chromium mostly waits)
        doms = [done.stdout for done in pool.map(lambda args: _chromium(*args), runs)][:len(pages)]
    for (page, title, content), dom in zip(pages, doms):
        assert re.search(rf"<title>{re.escape(title)}[^<]*</title>", dom), (page, dom[:500])
        assert content in dom, (page, content)
        image = np.asarray(Image.open(tmp_path / f"{page}.png").convert("L")).astype(int)
        assert image.shape == (700, 1000)
        assert (image < 128).mean() > 0.01 and (image > 200).mean() > 0.3, page  # text on a light page


# ---------------------------------------------------------------------------- the prose


def test_the_readmes_are_short_and_link_into_the_documentation():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 200
    assert len((ROOT / "bench" / "README.md").read_text(encoding="utf-8").splitlines()) <= 150
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", readme)
    local = [link for link in links if not re.match(r"\w+://", link)]
    for link in local:
        assert (ROOT / link).exists(), f"README.md links to {link}, which does not exist"
    for page in ("docs/ik.md", "docs/api.md", "docs/benchmark.md", "bench/README.md"):
        assert page in local, f"README.md does not link to {page}"


def test_no_run_history_or_work_diary_in_the_prose():
    """No dated notes, sessions or benchmark runs r1..r27 in the README, bench/README, these pages or kinik's
    docstrings and comments (the README's benchmark table carries its date: that one is allowed)."""
    diary = re.compile(r"\b(this|the|that|a|previous|next|last|each) session\b|\b20\d\d-\d\d-\d\d\b", re.I)
    runs = re.compile(r"\br([1-9]|1\d|2[0-7])\b")  # (in Markdown only: r2 is a fine name in code)
    prose = [ROOT / "README.md", ROOT / "bench" / "README.md", *DOCS.glob("*.md"), *(ROOT / "kinik").rglob("*.py")]
    for path in prose:
        text = path.read_text(encoding="utf-8")
        hits = [m.group(0) for m in diary.finditer(text)]
        if path.suffix == ".md":
            hits += [m.group(0) for m in runs.finditer(text)]
        if path == ROOT / "README.md":
            hits = [h for h in hits if not re.fullmatch(r"20\d\d-\d\d-\d\d", h)]
        assert not hits, f"{path.relative_to(ROOT)}: {hits[:5]}"
