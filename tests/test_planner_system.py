import json

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_homogame.cli import main
from drake_homogame.systems.planner import HomotopyPlanner


def test_planner_system_outputs_top_k_without_feedthrough(crossing):
    planner = HomotopyPlanner(crossing)
    assert not planner.HasDirectFeedthrough(0, 0)
    context = planner.CreateDefaultContext()
    # Mid-crossing: the robots 40 % of the way along their straight lines.
    x = np.array([a.start for a in crossing.agents])
    goals = np.array([a.goal for a in crossing.agents])
    x[:, :2] += 0.4 * (goals - x[:, :2])
    planner.get_input_port(0).FixValue(context, x.reshape(-1))
    simulator = Simulator(planner, context)
    simulator.AdvanceTo(0.05)
    plan = planner.GetOutputPort("plan").Eval(simulator.get_context())
    assert len(plan.top) == crossing.prefilter.top_k
    assert plan.num_valid >= crossing.prefilter.top_k
    scores = [c.score for c in plan.top]
    assert scores == sorted(scores)
    for cand in plan.top:
        for p in cand.paths:
            np.testing.assert_allclose(p.points[0], x[p.agent, :2])
            assert not p.points.flags.writeable


def test_homotopy_command_writes_paths_json_and_figures(tmp_path, capsys):
    assert main(["homotopy", "--progress", "0.4", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "paths.json").read_text())
    assert [a["name"] for a in data["agents"]] == ["R1", "R2", "R3"]
    for agent in data["agents"]:
        assert agent["paths"]
        for p in agent["paths"]:
            assert set(p["signature"]) == {"R1", "R2", "R3"} - {agent["name"]}
            assert set(p["signature"].values()) <= {"CW", "CCW", "S"}
            assert len(p["points"][0]) == 2
    assert len(data["top_k"]) == min(4, data["num_valid"]) >= 2
    assert data["top_k"][0]["score"] <= data["top_k"][-1]["score"]
    assert set(data["top_k"][0]["signatures"]) == {"R1", "R2", "R3"}
    for png in ("classes.png", "ranking.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
