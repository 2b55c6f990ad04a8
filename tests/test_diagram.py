from drake_homogame.cli import main
import numpy as np

from drake_homogame.config import ScriptedConfig, load_scenario
from drake_homogame.diagram import build_diagram, simulate

from pathlib import Path

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


def test_graphviz_names_systems_and_ports(tmp_path):
    out = tmp_path / "d.dot"
    assert main(["diagram", str(DIAGRAMS / "three_robot_crossing.yaml"), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("digraph")
    for name in ("controller", "R1", "R2", "R3", "joint_state_mux", "command_demux",
                 "state_logger", "command_logger", "diagnostics_logger",
                 "joint_state", "command", "diagnostics", "state"):
        assert name in text, name


def test_scripted_agent_follows_its_script_not_the_game():
    scenario = load_scenario(DIAGRAMS / "three_robot_crossing.yaml")
    scenario.agents[2].scripted = ScriptedConfig(waypoints=[[1.9, 1.0]], speed=0.4)
    scenario.simulation.time_limit = 3.0
    handles = build_diagram(scenario)
    assert "R3_script" in handles.diagram.GetGraphvizString()
    result = simulate(scenario, handles)
    start, end = result.states[0, 2], result.states[-1, 2]
    # Heading -2.1 rad, waypoint straight below: it turns toward it and drives at <= 0.4 m/s.
    assert end[1] < start[1] - 0.5
    assert abs(end[0] - 1.9) < 0.5
    step = np.linalg.norm(np.diff(result.states[:, 2, :2], axis=0), axis=1)
    assert step.max() <= 0.4 * 0.1 + 1e-6
