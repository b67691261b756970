"""The papers' experiment (kinik.paper) and the `kinik` command that shows it."""

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import kinik
from kinik import paper
from kinik.cli import main


@pytest.fixture(scope="module")
def runs():
    return paper.run()


def test_the_start_is_the_papers(runs):
    np.testing.assert_allclose(runs[0].positions[0], paper.START, atol=1e-12)


def test_every_method_reaches_the_target_unconstrained(runs):
    free = [r for r in runs if not r.plane]
    assert {r.method for r in free} == set(kinik.solvers.METHODS)
    for r in free:
        assert r.result.success, r.result
        assert r.distance < paper.PAPER_TOL  # the paper's tolerance on the distance
        # independent: FK of the returned q
        assert np.linalg.norm(kinik.load("kinova_j2n6s300").position(r.result.q) - paper.TARGET) == pytest.approx(
            r.distance, abs=1e-12)


def test_on_the_plane_every_method_reaches_the_projection_of_the_target(runs):
    on_plane = [r for r in runs if r.plane]
    c = paper.START[1]
    projection = np.array([paper.TARGET[0], c, paper.TARGET[2]])
    for r in on_plane:
        assert r.result.success, r.result
        assert r.plane_error < 1e-9
        assert np.linalg.norm(r.positions[-1] - projection) < paper.PAPER_TOL
        assert r.to_optimum == pytest.approx(np.linalg.norm(r.positions[-1] - projection), abs=1e-15)
        # every iterate after the first KKT step stays near the plane; the last is on it
        assert abs(r.positions[-1][1] - c) < 1e-9


def test_fewer_iterations_than_the_paper(runs):
    for r in runs:
        if r.plane and r.method in paper.PAPER:
            assert r.result.iterations < paper.PAPER[r.method]["iterations"]


def test_table_and_json_carry_the_papers_figures(runs):
    text = paper.table(runs)
    assert "46, 688.9 s" in text and "23, 397.8 s" in text
    data = json.loads(paper.to_json(runs))
    assert len(data["runs"]) == 8 and data["paper"]["newton"]["iterations"] == 46
    assert all(len(r["errors"]) == r["iterations"] + 1 for r in data["runs"])


def test_broken_joint_runs_keep_the_joint(tmp_path):
    runs = paper.run(plane=False, broken={"joint_3": 1.3}, methods=["levenberg-marquardt"])
    assert runs[0].result.q[2] == 1.3 and runs[0].broken == {"joint_3": 1.3}


def test_cli_paper_json(capsys):
    assert main(["paper", "--json", "--free"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {r["method"] for r in data["runs"]} == set(kinik.solvers.METHODS)
    assert all(not r["plane"] for r in data["runs"])


def test_cli_paper_prints_the_table_and_writes_the_plots(tmp_path, capsys):
    """(paper.plot, which the command calls, is tested here: drawing the six figures twice costs seconds)"""
    pytest.importorskip("matplotlib")
    assert main(["paper", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "gauss-newton" in out and "plots:" in out
    files = list(tmp_path.glob("*.png"))
    assert {"paths_2d_free.png", "paths_3d_free.png", "paths_2d_plane.png", "paths_3d_plane.png",
            "residuals.png", "convergence_order.png"} <= {f.name for f in files}
    assert all(f.stat().st_size > 10_000 for f in files)


def test_cli_paper_rejects_a_broken_joint_outside_its_limits(capsys, tmp_path):
    # (an empty --out: a kinik-out/ of an earlier `kinik paper` in the working folder would be refused first)
    assert main(["paper", "--broken", "joint_3=0.4", "--out", str(tmp_path)]) == 2  # joint 3: [pi - 2.65, pi + 2.65]
    assert "outside its limits" in capsys.readouterr().err


def test_cli_urdf_regenerates_the_committed_file(tmp_path):
    out = tmp_path / "k.urdf"
    assert main(["urdf", str(kinik.loading.robots_dir() / "kinova_j2n6s300.toml"), "-o", str(out)]) == 0
    assert out.read_text() == (kinik.loading.robots_dir() / "kinova_j2n6s300.urdf").read_text()


def test_cli_robots_lists_the_names(capsys):
    assert main(["robots"]) == 0
    names = capsys.readouterr().out.split()
    assert "kinova_j2n6s300" in names and "panda" in names


def test_cli_bad_input_is_an_error_message_not_a_traceback():
    proc = subprocess.run([sys.executable, "-m", "kinik.cli", "urdf", "no/such/table.toml"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "kinik: error:" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "kinik.cli", "paper", "--broken", "joint_3"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "JOINT=ANGLE" in proc.stderr


def test_the_tracked_line_stays_on_the_plane_and_ends_at_the_projection():
    c = paper.START[1]
    traj = paper.track_line(c, steps=20)
    assert traj.success and len(traj.positions) == 21
    assert np.abs(traj.positions[:, 1] - c).max() < 1e-9
    np.testing.assert_allclose(traj.positions[-1], [paper.TARGET[0], c, paper.TARGET[2]], atol=1e-6)
    np.testing.assert_allclose(traj.positions[0], paper.START, atol=1e-9)


# ---------------------------------------------------------------------------- convergence, for the plots


def fd_position_derivatives(robot: kinik.Robot, q: np.ndarray, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """p(q) and dp/dq (3 x nv) by central differences of Pinocchio's own FK (independent of kinik's Jacobians)."""
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(robot.frame_name(robot.frame_id()))

    def p(x):
        pin.framesForwardKinematics(model, data, x)
        return data.oMf[fid].translation.copy()

    J = np.column_stack([(p(q + h * e) - p(q - h * e)) / (2 * h) for e in np.eye(model.nv)])
    return p(q), J


def test_convergence_is_measured_against_finite_differences(runs):
    """distance, |c| and the KKT error |g + A^T lambda| of the plane runs, from FK and its finite
    differences: g = J^T (p - target), A = dp_y/dq, lambda by least squares."""
    robot = kinik.load("kinova_j2n6s300")
    projection = np.array([paper.TARGET[0], paper.START[1], paper.TARGET[2]])
    for r in runs:
        conv = paper.convergence(r, robot)
        optimum = projection if r.plane else paper.TARGET
        np.testing.assert_allclose(conv["distance"], np.linalg.norm(r.positions - optimum, axis=1), atol=1e-15)
        if not r.plane:
            assert set(conv) == {"distance"}
            continue
        kkt, gap = [], []
        for q in r.result.path:
            p, J = fd_position_derivatives(robot, q)
            g, A = J.T @ (p - paper.TARGET), J[1:2]
            lam = np.linalg.lstsq(A.T, -g, rcond=None)[0]
            kkt.append(np.linalg.norm(g + A.T @ lam))
            gap.append(abs(p[1] - r.c))
        np.testing.assert_allclose(conv["kkt"], kkt, rtol=1e-5, atol=1e-8)  # finite differences: ~1e-9
        np.testing.assert_allclose(conv["constraint"], gap, atol=1e-15)
        assert conv["kkt"][-1] < 1e-8 and conv["kkt"][0] > 1e-2  # from far off to the KKT point


def test_observed_orders():
    e = [0.5]
    for _ in range(4):
        e.append(e[-1] ** 2)  # quadratic
    np.testing.assert_allclose(paper.observed_orders(e), 2.0, rtol=1e-12)
    np.testing.assert_allclose(paper.observed_orders(0.3 * 0.5 ** np.arange(8)), 1.0, rtol=1e-12)  # linear
    assert len(paper.observed_orders([1.0, 0.1, 1e-20])) == 0  # the rounding level is left out
    assert len(paper.observed_orders([0.1, 0.01])) == 0


def test_exact_newton_converges_quadratically_in_the_papers_case(runs):
    for r in runs:
        if r.method == "newton":
            orders = paper.observed_orders(paper.convergence(r)["distance"])
            assert 1.6 < orders[-1] < 2.8, (r.plane, orders)
