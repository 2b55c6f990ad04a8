import subprocess
import sys

import pytest

from drake_homogame.cli import main
from drake_homogame.config import ScenarioError, apply_overrides, load_scenario, load_scenario_text

TWO = """
agents:
  - {name: A, start: [0.0, 0.0, 0.0], goal: [4.0, 0.0]}
  - {name: B, start: [4.0, 1.0, 3.14], goal: [0.0, 1.0]}
"""


def test_agents_only_file_takes_paper_defaults():
    s = load_scenario_text(TWO)
    assert s.agent_names == ["A", "B"]
    assert (s.control.dt, s.control.horizon) == (0.1, 40)
    assert (s.limits.v_min, s.limits.v_max, s.limits.omega_min, s.limits.omega_max) == (0.0, 0.55, -0.5, 0.5)
    assert (s.weights.w_x, s.weights.w_y, s.weights.w_v, s.weights.w_omega) == (100, 100, 1, 30)
    assert s.game.solver == "sqp-rti" and s.game.min_distance == 1.0


def test_unnamed_agents_get_default_names():
    s = load_scenario_text("agents: [{start: [0, 0, 0], goal: [3, 0]}, {start: [0, 2, 0], goal: [3, 2]}]")
    assert s.agent_names == ["R1", "R2"]


def test_solver_selectable_in_yaml():
    assert load_scenario_text(TWO + "game: {solver: ipopt}\n").game.solver == "ipopt"


def test_a_number_written_1e_3_is_a_number_in_a_file_and_in_set():
    s = load_scenario_text(TWO + "game: {rti_qp_tolerance: 1e-3}\n")
    assert s.game.rti_qp_tolerance == 1e-3
    assert apply_overrides(s, ["game.rti_qp_tolerance=2e-4"]).game.rti_qp_tolerance == 2e-4
    with pytest.raises(ScenarioError, match="game.rti_qp_tolerance: expected a number, got 'tight'"):
        apply_overrides(s, ["game.rti_qp_tolerance=tight"])


def test_scripted_agent_loads():
    s = load_scenario_text(TWO + "  - {name: H, start: [2, -3, 1.57], goal: [2, 3], "
                                 "scripted: {waypoints: [[2, 0], [2, 3]], speed: 0.4}}\n")
    assert s.agents[2].scripted.waypoints == [[2.0, 0.0], [2.0, 3.0]]


BAD = [
    ("agents:\n  - {name: A, start: [0, 0, 0], goal: [4, 0]}\n", "agents: need at least 2 agents, got 1"),
    (TWO.replace("goal: [4.0, 0.0]", "goal: [.nan, 0.0]"), "agents[0].goal[0]: must be finite, got nan"),
    (TWO.replace("start: [0.0, 0.0, 0.0]", "start: [0.0, .inf, 0.0]"), "agents[0].start[1]: must be finite, got inf"),
    (TWO + "simulation: {time_limit: .nan}\n", "simulation.time_limit: must be finite, got nan"),
    (TWO.replace("start: [4.0, 1.0, 3.14]", "start: [0.3, 0.3, 3.14]"),
     "agents[1].start: [0.3, 0.3] is 0.42 m from agents[0].start, closer than 2 x robot_radius = 0.70 m"),
    (TWO.replace("goal: [0.0, 1.0]", "goal: [3.6, 0.2]"),
     "agents[1].goal: [3.6, 0.2] is 0.45 m from agents[0].goal, closer than 2 x robot_radius = 0.70 m"),
    (TWO.replace("goal: [4.0, 0.0]", "goal: [0.0, 0.0]"), "agents[0].goal: [0.0, 0.0] equals its start [0.0, 0.0]"),
    (TWO + "control: {dt: 0.0}\n", "control.dt: must be positive, got 0.0"),
    (TWO + "control: {horizon: -5}\n", "control.horizon: must be positive, got -5"),
    (TWO + "limits: {v_max: -0.1}\n", "limits.v_max: must be positive, got -0.1"),
    (TWO + "simulation: {time_limit: 0}\n", "simulation.time_limit: must be positive, got 0"),
    (TWO + "limits: {v_min: 0.6}\n", "limits.v_min: 0.6 is above limits.v_max 0.55"),
    (TWO + "limits: {omega_min: 0.7}\n", "limits.omega_min: 0.7 is above limits.omega_max 0.5"),
    (TWO + "limitz: {v_max: 1}\n", "limitz: unknown field 'limitz'"),
    (TWO.replace("goal: [4.0, 0.0]", "goal: [4.0, 0.0], colour: red"), "agents[0].colour: unknown field 'colour'"),
    (TWO + "game: {solver: cplex}\n", "game.solver: unknown solver 'cplex' (choose from snopt, ipopt, sqp-rti)"),
    (TWO + "game: {recovery_ramp: fast}\n", "game.recovery_ramp: unknown 'fast' (choose from unicycle, top-speed)"),
    (TWO + "control: {horizon: 2.5}\n", "control.horizon: expected an integer, got 2.5"),
    (TWO + "game: {rti_screen_distance: 0}\n", "game.rti_screen_distance: must be positive, got 0.0"),
    (TWO + "game: {rti_retry_steps: -1}\n", "game.rti_retry_steps: must be 0 or more, got -1"),
    (TWO + "game: {rti_tail_step: 0}\n", "game.rti_tail_step: must be positive, got 0"),
    (TWO + "game: {rti_fine_stages: -2}\n", "game.rti_fine_stages: must be 0 or more, got -2"),
    (TWO + "game: {replay_tolerance: -0.1}\n", "game.replay_tolerance: must be 0 or more, got -0.1"),
    (TWO + "game: {rti_give_up_violation: -0.5}\n", "game.rti_give_up_violation: must be positive, got -0.5"),
    (TWO.replace("start: [0.0, 0.0, 0.0]", "start: [0.0, 0.0]"), "agents[0].start: expected [x, y, theta], got [0.0, 0.0]"),
    ("agents: [{name: A, start: [0, 0, 0], goal: [4, 0]\n", "<string>: malformed YAML at line 2, column 1"),
    ("- just\n- a list\n", "<string>: expected a mapping at the top level"),
]


@pytest.mark.parametrize("text,message", BAD, ids=[m.split(":")[0] + str(n) for n, (_, m) in enumerate(BAD)])
def test_bad_scenario_message(text, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario_text(text)
    msg = str(info.value)
    assert message in msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match=r"^scenario: no such file '.*nope.yaml'$"):
        load_scenario(tmp_path / "nope.yaml")


def test_unreadable_file(tmp_path):
    path = tmp_path / "dir.yaml"
    path.mkdir()
    with pytest.raises(ScenarioError, match=r"^scenario: cannot read '.*dir.yaml': "):
        load_scenario(path)


def test_cli_bad_file_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(TWO + "control: {dt: -1}\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"homogame: error: {bad}: control.dt: must be positive, got -1.0"
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_cli_subprocess_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("agents: [{start: [0, 0, 0], goal: [1, 1]}]\n")
    proc = subprocess.run([sys.executable, "-m", "drake_homogame.cli", "run", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"homogame: error: {bad}: agents: need at least 2 agents, got 1"


def test_swapping_places_is_allowed():
    s = load_scenario_text("agents: [{start: [0, 0, 0], goal: [4, 0]}, {start: [4, 0, 3.14], goal: [0, 0]}]")
    assert s.num_agents == 2


def test_the_paper_preset_is_the_published_method():
    from drake_homogame.cli import resolve_preset
    from drake_homogame.config import preset_assignments

    assert sorted(preset_assignments(resolve_preset("paper"))) == sorted([
        "planner.others=snapshot", "planner.neighbours=20", "homotopy.selection=potential", "homotopy.free_candidate=false",
        "homotopy.goal_turn=false", "homotopy.conflict_delay=false", "homotopy.nearest_warm_start=false",
        "prediction.mode=player", "game.fallback=brake",
        "game.recovery_ramp=top-speed", "game.rti_row_stride=1", "game.rti_tail_step=1"])


def test_a_missing_preset_names_the_known_ones(capsys):
    from drake_homogame.cli import main

    assert main(["run", "--preset", "nope"]) == 2
    assert "--preset: no preset 'nope' (known: paper)" in capsys.readouterr().err
