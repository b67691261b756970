"""The benchmark harness runs end to end (so it cannot rot), and judges success itself.

No timing is asserted here: speed targets are ratios against a peer in the same run.
"""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

import kinik
from bench import ik
from bench.__main__ import main
from bench.peers import PEER_GROUPS, Attempt, KinikPeer, Peer, PeerUnavailable, make_peers

ROBOTS = ["kinova_j2n6s300", "panda"]
N = 5

#: the module each peer needs; a peer that is not importable is skipped, saying so
PEER_MODULES = {"rtb": "roboticstoolbox", "tracik": "pytracik", "pink": "pink", "ikpy": "ikpy"}


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return kinik.load(request.param)


class Liar(Peer):
    """Claims success every time and returns a wrong q (the target's q, one joint moved)."""

    def __init__(self):
        super().__init__(name="liar")

    def setup(self, robot, start, budget, seed):
        self.robot = robot

    def prepare(self, T):
        return T

    def solve(self, target):
        q = self.robot.random_configuration(np.random.default_rng(1))
        return Attempt(q, True, 1, 1)


class Oracle(Peer):
    """Returns each target's own q but claims failure; or the same pose outside the limits."""

    def __init__(self, targets, outside=False):
        super().__init__(name="oracle-outside" if outside else "oracle")
        self.by_id = {id(t.T): t.q for t in targets}
        self.outside = outside

    def setup(self, robot, start, budget, seed):
        self.robot = robot

    def prepare(self, T):
        return T

    def solve(self, T):
        q = self.by_id[id(T)].copy()
        if self.outside:  # joint 0 of the Kinova turns +-2 pi: the same pose, beyond the limit
            q[0] += 2 * np.pi if q[0] > 0 else -2 * np.pi
        return Attempt(q, False, None, None)


def test_success_comes_from_the_benchmarks_own_check():
    robot = kinik.load("kinova_j2n6s300")
    assert np.isclose(robot.upper[0], 2 * np.pi) and np.isclose(robot.lower[0], -2 * np.pi)
    targets = ik.make_targets(robot, N, seed=3)
    check = ik.Checker(robot)
    for peer in (Liar(), Oracle(targets), Oracle(targets, outside=True)):
        peer.setup(robot, ik.start_configuration(robot), 0.005, 0)
        row = ik.summarize(ik.run_solver(peer, targets, check))
        if peer.name == "liar":
            assert row["successes"] == 0 and row["claimed"] == N and row["false_claims"] == N
            assert row["fail_pose"] == N
        elif peer.name == "oracle":  # right answers, "failed" claims: counted as successes
            assert row["successes"] == N and row["claimed"] == 0 and row["false_claims"] == 0
        else:  # right pose, outside the limits: failures, for the limits alone
            assert row["successes"] == 0 and row["fail_limits_only"] == N and row["fail_pose"] == 0


def test_checker_uses_pinocchio_fk(robot):
    check = ik.Checker(robot)
    q = robot.random_configuration(np.random.default_rng(5))
    T = robot.fk(q)
    assert check(q, T)[0] and check(q, T)[1] < 1e-12
    ok, err, inside = check(q + 1e-3, T)
    assert not ok and err > 1e-5
    assert check(None, T) == (False, float("inf"), False)
    assert not check(np.full(robot.nq, np.nan), T)[0]


def test_targets_are_seeded_and_within_limits(robot):
    a, b = ik.make_targets(robot, 4, 7), ik.make_targets(robot, 4, 7)
    for s, t in zip(a, b):
        assert np.array_equal(s.q, t.q) and robot.within_limits(s.q)
    assert robot.within_limits(ik.start_configuration(robot))


def test_kinova_starts_at_the_papers_q0():
    assert np.allclose(ik.start_configuration(kinik.load("kinova_j2n6s300")), ik.PAPER_Q0)


def test_kinik_rows_write_json_and_markdown(robot, tmp_path):
    res = ik.run_robot(robot.name, n=N, seed=0, peers=["kinik"], out=tmp_path, warmup=1, log=lambda s: None)
    data = json.loads((tmp_path / f"{robot.name}.json").read_text())
    md = (tmp_path / f"{robot.name}.md").read_text()
    names = [r["name"] for r in data["rows"]]
    assert len(names) == len(PEER_GROUPS["kinik"]())
    assert data["reference_row"] == ik.REFERENCE_ROW
    for row in data["rows"]:
        assert row["available"] and row["n_targets"] == N
        assert 0 <= row["success_pct"] <= 100 and row["time_us"]["median"] > 0
        assert row["successes"] + row["fail_pose"] + row["fail_no_answer"] + row["fail_limits_only"] == N
        assert row["name"] in md
    ref = data["rows"][0]
    assert ref["ratio"]["time_us_median"] == pytest.approx(1.0)
    assert "| solver |" in md and "Single calls" in md
    assert res["single_call_us"]["pinocchio FK (forwardKinematics + updateFramePlacement)"] > 0


@pytest.mark.parametrize("group", sorted(PEER_MODULES))
def test_each_installed_peer_runs(group, robot, tmp_path):
    module = PEER_MODULES[group]
    if importlib.util.find_spec(module) is None:
        pytest.skip(f"peer {group!r} is not installed (no module {module!r}): pip install -e '.[bench]'")
    res = ik.run_robot(robot.name, n=N, seed=0, peers=["kinik", group], out=tmp_path, warmup=1,
                       max_targets={"ikpy": 2}, log=lambda s: None)
    rows = [r for r in res["rows"] if not r["name"].startswith("kinik")]
    assert rows, f"no rows for {group}"
    for row in rows:
        assert row["available"], f"{row['name']} did not set up: {row.get('reason')}"
        assert row["n_targets"] == (2 if group == "ikpy" else N)
        assert "ratio" in row
        if "fk error vs pinocchio" in row["settings"]:  # the setup's FK agreement check ran
            assert row["settings"]["fk error vs pinocchio"] <= 1e-9


def test_unavailable_peer_is_reported_not_dropped(tmp_path):
    class Missing(Peer):
        def __init__(self):
            super().__init__(name="missing")

        def setup(self, robot, start, budget, seed):
            raise PeerUnavailable("not installed (test)")

    res = ik.run_robot("panda", n=2, peers=[KinikPeer(), Missing()], out=tmp_path, warmup=0, log=lambda s: None)
    row = next(r for r in res["rows"] if r["name"] == "missing")
    assert row["available"] is False and "not installed" in row["reason"]
    assert "not available: not installed (test)" in (tmp_path / "panda.md").read_text()


def test_make_peers_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown peer"):
        make_peers(["kinik", "nope"])
    assert make_peers(["rtb", "kinik"])[0].name.startswith("kinik")


def test_cli_quick(tmp_path, capsys):
    assert main(["--robot", "panda", "--quick", "--peers", "kinik", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "panda.json").is_file() and (tmp_path / "panda.md").is_file()
    assert "kinik levenberg-marquardt" in capsys.readouterr().out


def test_paper_case_runs(tmp_path):
    res = ik.paper_case(repeats=1, tols=(1e-3,), out=tmp_path, log=lambda s: None)
    kin = [r for r in res["rows"] if r["solver"].startswith("kinik")]
    assert len(kin) == 4 and all(r["iterations"] is not None for r in kin)
    assert (tmp_path / "paper.md").read_text().count("| kinik") == 4


def test_readme_quotes_the_results(tmp_path):
    (tmp_path / "panda.md").write_text("## panda: a table\n\n| a |\n")
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- results:panda -->\nold\n<!-- /results:panda -->\n<!-- results:none -->\n<!-- /results:none -->\n")
    assert ik.update_readme(tmp_path, readme) == ["panda"]
    text = readme.read_text()
    assert "#### panda: a table" in text and "old" not in text and text.startswith("intro\n")
