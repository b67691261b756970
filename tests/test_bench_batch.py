"""python -m bench batch: runs (a few targets, one run), judges success from the returned q, writes its report."""

from __future__ import annotations

import json

import pytest

from bench.batch import run_batch


def test_bench_batch_small(tmp_path):
    pytest.importorskip("roboticstoolbox", reason="pip install -e '.[bench]'")
    res = run_batch("kinova_j2n6s300", n=12, runs=2, peers=["rtb"], out=tmp_path, log=lambda s: None)
    names = [r["name"] for r in res["rows"]]
    assert names[0] == "kinik solve_many, workers=1" and names[-1] == "rtb ik_LM loop"
    for r in res["rows"]:
        assert len(r["seconds"]) == 2 and len(r["success_pct"]) == 2
        assert r["ratio_to_rtb_median"] > 0
    assert res["rows"][0]["success_pct"] == [100.0, 100.0]
    saved = json.loads((tmp_path / "batch.json").read_text())
    assert saved["n_targets"] == 12
    assert "| kinik solve_many, workers=1 | 100.00-100.00 |" in (tmp_path / "batch.md").read_text()
