"""End to end: ``homogame run`` on the default scenario, with the baseline game."""

import json

import pytest

from drake_homogame.cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "--controller", "baseline", "--out", str(out)]) == 0
    return out


def test_all_robots_reach_their_goals_without_collision(run_dir):
    m = json.loads((run_dir / "metrics.json").read_text())
    assert m["controller"] == "baseline"
    assert m["success"] is True
    assert m["collisions"] == 0
    assert m["min_inter_agent_distance"] >= 0.95
    assert [a["name"] for a in m["agents"]] == ["R1", "R2", "R3"]
    for a in m["agents"]:
        assert a["reached"] and 5.0 < a["completion_time"] < m["sim_time"] + 1e-9
        assert a["path_length"] > 5.5


def test_metrics_json_has_the_documented_format(run_dir):
    m = json.loads((run_dir / "metrics.json").read_text())
    for key in ("controller", "success", "collisions", "solver_failures", "sim_time",
                "min_inter_agent_distance", "mean_inter_agent_distance", "agents", "step_time_ms"):
        assert key in m
    assert {"mean", "std"} <= set(m["step_time_ms"]["game"])
    assert m["step_time_ms"]["game"]["mean"] > 0


def test_outputs_written(run_dir):
    assert (run_dir / "trajectories.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (run_dir / "trajectories.csv").read_text().splitlines()
    assert rows[0] == "t,agent,x,y,theta"
    assert rows[1].split(",")[1] == "R1" and len(rows) > 100
