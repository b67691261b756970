"""The `kinik` command's failures: every KinikError is one line on stderr and exit code 2,
output paths are checked before any work is done (issue 15, items 11 and 12; issue 28), an existing file
is overwritten only with --force, and a malformed targets CSV is refused naming its line (issue 28)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kinik.cli import load_targets, main, read_csv_targets
from kinik.errors import InvalidInputError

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


def test_view_with_a_bad_scene_is_one_line(tmp_path, capsys):
    """`kinik view ROBOT --scene FILE.urdf`: a missing file, or a URDF with no <collision> element, is one line
    on stderr and exit code 2, before anything is drawn or written."""
    pytest.importorskip("meshcat")
    out = tmp_path / "x.html"
    assert main(["view", "kinova_j2n6s300", "--scene", str(tmp_path / "cell.urdf"), "--html", str(out)]) == 2
    assert f"URDF file {str(tmp_path / 'cell.urdf')!r} does not exist" in one_line_error(capsys, "kinik view: ")
    empty = tmp_path / "empty.urdf"
    empty.write_text('<robot name="cell"><link name="world"><visual><geometry><box size="1 1 1"/></geometry>'
                     '</visual></link></robot>')
    assert main(["view", "kinova_j2n6s300", "--scene", str(empty), "--html", str(out)]) == 2
    assert f"{empty} has no <collision> element" in one_line_error(capsys, "kinik view: ")
    assert not out.exists()


def test_the_installed_command_prints_one_line_and_exits_2(latin1_table):
    """The same through a real process: what a shell user sees."""
    proc = subprocess.run([sys.executable, "-m", "kinik.cli", "urdf", str(latin1_table), "-o", "/nonexistent/x.urdf"],
                          capture_output=True, text=True, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == "" and proc.stderr.count("\n") == 1
    assert proc.stderr.startswith("kinik: error: cannot write '/nonexistent/x.urdf'")


# ----------------------------------------------------------------------------- existing files and --force
def test_urdf_overwrites_an_existing_file_only_with_force(tmp_path, capsys):
    out = tmp_path / "k.urdf"
    out.write_text("keep me")
    assert main(["urdf", str(TABLE), "-o", str(out)]) == 2
    assert f"cannot write {str(out)!r}: the file exists; give --force to overwrite it" in one_line_error(capsys)
    assert out.read_text() == "keep me"
    assert main(["urdf", str(TABLE), "-o", str(out), "--force"]) == 0
    assert out.read_text() == URDF.read_text()


def test_paper_keeps_existing_plots_without_force(tmp_path, capsys):
    (tmp_path / "residuals.png").write_text("keep me")
    assert main(["paper", "--free", "--out", str(tmp_path)]) == 2  # before solving
    err = one_line_error(capsys)
    assert f"{str(tmp_path / 'residuals.png')!r}: the file exists; give --force" in err
    (tmp_path / "residuals.png").unlink()
    (tmp_path / "paths_2d_plane.png").mkdir()  # a folder where a --plane plot goes: only --plane minds it
    assert main(["paper", "--plane", "--out", str(tmp_path), "--force"]) == 2
    assert "it is a folder; give a file name" in one_line_error(capsys)


def test_view_keeps_an_existing_html_without_force(tmp_path, capsys):
    out = tmp_path / "v.html"
    out.write_text("keep me")
    assert main(["view", "ur5", "--html", str(out)]) == 2  # before loading: no meshcat needed to say so
    assert f"cannot write --html {str(out)!r}: the file exists; give --force" in one_line_error(capsys, "kinik view: ")
    assert out.read_text() == "keep me"


def test_reach_checks_its_folder_and_files_before_any_work(tmp_path, capsys):
    (tmp_path / "reachability.npz").write_text("keep me")
    assert main(["reach", "kinova_j2n6s300", "--out", str(tmp_path), "--quiet"]) == 2
    assert f"{str(tmp_path / 'reachability.npz')!r}: the file exists; give --force" in one_line_error(capsys)
    assert (tmp_path / "reachability.npz").read_text() == "keep me"
    (tmp_path / "reachability.npz").unlink()
    (tmp_path / "reachability.png").mkdir()
    assert main(["reach", "kinova_j2n6s300", "--out", str(tmp_path), "--quiet", "--force"]) == 2
    assert "reachability.png' : it is a folder" in one_line_error(capsys).replace("':", "' :")
    assert main(["reach", "kinova_j2n6s300", "--out", str(URDF / "maps"), "--quiet"]) == 2
    assert f"{str(URDF)!r} is a file" in one_line_error(capsys)


def test_reach_refuses_a_grid_that_cannot_fit_in_memory(tmp_path, capsys):
    """--resolution 1e-6 m: 1.9 million voxels an edge; refused with the size, before the grid or the folder is made."""
    out = tmp_path / "maps"
    assert main(["reach", "kinova_j2n6s300", "--resolution", "1e-6", "--out", str(out), "--quiet"]) == 2
    err = one_line_error(capsys)
    assert "resolution=1e-06 m gives 1,9" in err and " EB of memory" in err and "coarsen the resolution" in err
    assert not out.exists()


# ----------------------------------------------------------------------------- kinik solve's output path
@pytest.fixture
def positions(tmp_path) -> Path:
    import kinik

    robot = kinik.load("kinova_j2n6s300")
    path = tmp_path / "p.npy"
    np.save(path, np.array([robot.fk(q).translation for q in robot.random_configurations(3, np.random.default_rng(4))]))
    return path


@pytest.mark.parametrize("where, reason", [
    ("missing-folder", "No such file or directory (the folder '{tmp}/no' does not exist)"),
    ("proc", "No such file or directory"),
    ("folder", "it is a folder; give a file name"),
    ("file-as-folder", "Not a directory ('{tmp}/p.npy' is a file, not a folder)"),
])
def test_solve_to_an_unwritable_out_fails_before_any_work(where, reason, positions, tmp_path, capsys):
    if where == "proc" and not os.path.isdir("/proc/self"):
        pytest.skip("no /proc on this system")
    out = {"missing-folder": f"{tmp_path}/no/r.npz", "proc": "/proc/r.npz", "folder": f"{tmp_path}/r.npz",
           "file-as-folder": f"{positions}/r.npz"}[where]
    if where == "folder":
        Path(out).mkdir()
    # a robot that does not exist: the output is checked first, so this error is never reached
    assert main(["solve", "no_such_robot", "--targets", str(positions), "--out", out]) == 2
    assert f"cannot write {out!r}: {reason.format(tmp=tmp_path)}" in one_line_error(capsys)
    assert not (tmp_path / "no").exists()


def test_solve_overwrites_an_existing_out_only_with_force(positions, tmp_path, capsys):
    import kinik

    out = tmp_path / "r.npz"
    out.write_text("keep me")
    assert main(["solve", "no_such_robot", "--targets", str(positions), "--out", str(out)]) == 2
    assert f"cannot write {str(out)!r}: the file exists; give --force to overwrite it" in one_line_error(capsys)
    assert out.read_text() == "keep me"
    (tmp_path / "r2.npz").write_text("keep me")  # --out r2 is written as r2.npz: the check is of that file
    assert main(["solve", "kinova_j2n6s300", "--targets", str(positions), "--out", str(tmp_path / "r2")]) == 2
    assert "r2.npz' : the file exists" in one_line_error(capsys).replace("':", "' :")
    assert main(["solve", "kinova_j2n6s300", "--targets", str(positions), "--out", str(out), "--force",
                 "--workers", "1"]) == 0
    capsys.readouterr()
    res = kinik.BatchResult.load(out)
    robot = kinik.load("kinova_j2n6s300")
    assert res.success.all()
    for q, p in zip(res.q, np.load(positions)):  # against Pinocchio's FK
        assert np.linalg.norm(robot.fk(q).translation - p) < 1e-6


# ----------------------------------------------------------------------------- targets CSV
def _write(tmp_path, text: str | bytes, name: str = "t.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def test_csv_with_and_without_a_header_and_with_a_bom(tmp_path):
    rows = "0.3,0.2,0.5\n-0.1,0.4,0.6\n"
    want = np.array([[0.3, 0.2, 0.5], [-0.1, 0.4, 0.6]])
    for text in (rows, "x,y,z\n" + rows, " X , Y , Z \n\n# a comment\n" + rows + "\n"):
        np.testing.assert_array_equal(load_targets(_write(tmp_path, text)), want)
        np.testing.assert_array_equal(load_targets(_write(tmp_path, "\ufeff" + text)), want)  # a spreadsheet's BOM
    values, lines = read_csv_targets(_write(tmp_path, "\ufeffx,y,z\n\n" + rows))
    assert lines.tolist() == [3, 4]
    poses = load_targets(_write(tmp_path, "\ufeffx,y,z,qx,qy,qz,qw\n0.3,0.2,0.5,0,0,0.7071067811865476,0.7071067811865476\n"))
    np.testing.assert_allclose(poses[0], [[0, -1, 0, 0.3], [1, 0, 0, 0.2], [0, 0, 1, 0.5], [0, 0, 0, 1]], atol=1e-15)


@pytest.mark.parametrize("text, message", [
    # a typo in the first row is a bad row, not a header to skip
    ("0.3,x0.2,0.5\n0.1,0.2,0.3\n", "cannot read t.csv: line 1: column 2 (y) 'x0.2' is not a number"),
    ("\ufeff0.3,x0.2,0.5\n", "cannot read t.csv: line 1: column 2 (y) 'x0.2' is not a number"),
    ("x,y,zz\n0.1,0.2,0.3\n", "cannot read t.csv: line 1: 'x,y,zz' is not a header of the columns; expected N rows"),
    ("x,y,z\n0.1,0.2,0.3\n0.1,0.2,0.3,0,0,0,1\n",
     "cannot read t.csv: line 3 has 7 columns, the header (line 1) has 3: every row must have the same columns"),
    ("0.1,0.2,0.3,0,0,0,1\n\n0.1,0.2,0.3\n",
     "cannot read t.csv: line 3 has 3 columns, the first row (line 1) has 7: every row must have the same columns"),
    ("x,y,z\n0.1,0.2,0.3\n0.1,0.2,O.3\n0.1,0.2,0.3\n", "cannot read t.csv: line 3: column 3 (z) 'O.3' is not a number"),
    ("x,y,z\n0.1,,0.3\n", "cannot read t.csv: line 2: column 2 (y) '' is not a number"),
    ("0.1 0.2 0.3\n", "cannot read t.csv: line 1 has 1 columns; expected N rows of x,y,z (positions, m) or "
                      "x,y,z,qx,qy,qz,qw (poses) (columns are separated by commas)"),
    ("0.1,0.2\n", "cannot read t.csv: line 1 has 2 columns; expected N rows"),
    ("x,y,z\n0.1,0.2,0.3\n0.1,nan,0.3\n", "t.csv line 3: row 1 has NaN or inf entries"),
    ("x,y,z,qx,qy,qz,qw\n\n0.1,0.2,0.3,0,0,0,2\n", "t.csv line 3: row 0's quaternion (qx qy qz qw) = [0.0, 0.0, 0.0, "
                                                    "2.0] is not a unit quaternion"),
    ("x,y,z\n", "t.csv has no targets"),
    (b"x,y,z\n0.1,0.2,0.3\xe9\n", "cannot read t.csv: not UTF-8 text (byte 0xe9 at offset 17)"),
])
def test_a_malformed_csv_is_one_line_naming_its_line(text, message, tmp_path, capsys):
    path = _write(tmp_path, text)
    with pytest.raises(InvalidInputError) as err:
        load_targets(path)
    assert message in str(err.value)
    assert main(["solve", "kinova_j2n6s300", "--targets", str(path), "--out", str(tmp_path / "r.npz")]) == 2
    assert message in one_line_error(capsys)
    assert not (tmp_path / "r.npz").exists()
