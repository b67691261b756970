"""The `kinik` command's failures: every KinikError is one line on stderr and exit code 2,
and output paths are checked before any work is done (issue 15, items 11 and 12)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from kinik.cli import main

REPO = Path(__file__).resolve().parents[1]
TABLE = REPO / "robots" / "kinova_j2n6s300.toml"
URDF = REPO / "robots" / "kinova_j2n6s300.urdf"


def one_line_error(capsys, prefix: str = "kinik: error: ") -> str:
    """The single line main printed on stderr (no traceback); stdout empty."""
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith(prefix) and err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


@pytest.fixture
def latin1_table(tmp_path) -> Path:
    path = tmp_path / "latin1.toml"
    path.write_bytes(TABLE.read_text().replace("kinova_j2n6s300", "bras_articulé").encode("latin-1"))
    return path


def test_urdf_writes_the_generated_urdf(tmp_path, capsys):
    from kinik.dh import dh_to_urdf, load_dh

    assert main(["urdf", str(TABLE), "-o", str(tmp_path / "k.urdf")]) == 0
    assert capsys.readouterr().out == f"wrote {tmp_path / 'k.urdf'}\n"
    assert (tmp_path / "k.urdf").read_text() == dh_to_urdf(load_dh(TABLE)) == URDF.read_text()
    assert main(["urdf", str(TABLE)]) == 0
    assert capsys.readouterr().out == URDF.read_text()


def test_urdf_of_a_non_utf8_table_is_one_line(latin1_table, capsys):
    assert main(["urdf", str(latin1_table)]) == 2
    err = one_line_error(capsys)
    assert "latin1.toml: not UTF-8 text (byte 0xe9 at offset" in err


def test_urdf_of_a_missing_table_is_one_line(tmp_path, capsys):
    assert main(["urdf", str(tmp_path / "nope.toml")]) == 2
    assert "DH table file not found" in one_line_error(capsys)


@pytest.mark.parametrize("where, reason", [
    ("folder", "it is a folder; give a file name"),
    ("missing-parent", "No such file or directory"),
    ("proc", "No such file or directory"),
])
def test_urdf_to_an_unwritable_output_is_one_line_before_any_work(where, reason, tmp_path, capsys):
    if where == "proc" and not os.path.isdir("/proc/self"):
        pytest.skip("no /proc on this system")
    output = {"folder": str(tmp_path), "missing-parent": str(tmp_path / "no" / "k.urdf"), "proc": "/proc/x"}[where]
    bad_table = tmp_path / "bad.toml"
    bad_table.write_text("not = [a table")  # the output is checked first: this error is never reached
    assert main(["urdf", str(bad_table), "-o", output]) == 2
    err = one_line_error(capsys)
    assert f"cannot write {output!r}: {reason}" in err
    assert not (tmp_path / "no").exists()


def test_the_output_check_leaves_no_file_behind(tmp_path, capsys):
    """The check opens the output to prove it can be written; a file it made is gone if the table is bad."""
    bad_table = tmp_path / "bad.toml"
    bad_table.write_text("not = [a table")
    assert main(["urdf", str(bad_table), "-o", str(tmp_path / "k.urdf")]) == 2
    assert "bad TOML syntax" in one_line_error(capsys)
    assert not (tmp_path / "k.urdf").exists()


def test_paper_out_naming_a_file_fails_before_the_table(tmp_path, capsys):
    existing = tmp_path / "results.txt"
    existing.write_text("keep me")
    assert main(["paper", "--out", str(existing)]) == 2  # no solving: the path is checked first
    assert f"cannot write plots into {str(existing)!r}: it is a file, not a folder" in one_line_error(capsys)
    assert main(["paper", "--out", str(existing / "plots")]) == 2
    assert f"cannot make the folder {str(existing / 'plots')!r}: {str(existing)!r} is a file" in one_line_error(capsys)
    assert existing.read_text() == "keep me"


def test_view_of_a_non_utf8_table_is_one_line(latin1_table, capsys):
    pytest.importorskip("meshcat")
    assert main(["view", str(latin1_table)]) == 2
    assert "not UTF-8 text" in one_line_error(capsys, prefix="kinik view: ")


def test_the_installed_command_prints_one_line_and_exits_2(latin1_table):
    """The same through a real process: what a shell user sees."""
    proc = subprocess.run([sys.executable, "-m", "kinik.cli", "urdf", str(latin1_table), "-o", "/nonexistent/x.urdf"],
                          capture_output=True, text=True, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == "" and proc.stderr.count("\n") == 1
    assert proc.stderr.startswith("kinik: error: cannot write '/nonexistent/x.urdf'")
