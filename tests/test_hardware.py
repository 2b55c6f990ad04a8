"""Jackal hardware interface (issue 7), offline: the real rosbridge protocol over a real
WebSocket to FakeJackalLab, which simulates the robots and the VICON."""

import _thread
import json
import math
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_homogame.config import LimitsConfig, SafetyConfig, ScenarioError, load_scenario, load_scenario_text
from drake_homogame.diagram import EXPORTED_OUTPUTS, build_diagram, run_on_jackals, simulate
from drake_homogame.game.baseline import BaselineGame
from drake_homogame.hardware.fleet import FleetError, JackalFleet
from drake_homogame.hardware.messages import pose_from_transform, transform_message, yaw_from_quaternion
from drake_homogame.hardware.rig import FakeJackalLab
from drake_homogame.hardware.safety import (CommandFilter, Fault, RobotSafetyFilter, blocks_forward_motion,
                                            pose_fault)
from drake_homogame.mcap_log import read_mcap
from drake_homogame.metrics import compute_metrics
from drake_homogame.systems import PotentialGameMpc
from drake_homogame.systems.jackal import JackalInterface

LAB = Path(__file__).resolve().parent.parent / "diagrams" / "hardware" / "jackal_lab.yaml"
R1_CMD, R2_CMD = "/j100_0001/cmd_vel", "/j100_0002/cmd_vel"


@pytest.fixture
def lab():
    """The lab scenario pointed at a FakeJackalLab on a free local port."""
    scenario = load_scenario(LAB)
    rig = FakeJackalLab.from_scenario(scenario)
    scenario.plant.host, scenario.plant.port = "127.0.0.1", rig.start()
    scenario.plant.reconnect_delay = 0.2
    yield scenario, rig
    rig.stop()


def wait_for(condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


class Ticker:
    """Stands in for the Simulator's publish events: R1 asks for ``command`` every dt."""

    def __init__(self, fleet, command=(0.4, 0.0)):
        self.fleet, self.command = fleet, command
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.wait(self.fleet.dt):
            self.fleet.send_command("R1", self.command)
            self.fleet.send_command("R2", self.command)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


# ---------------------------------------------------------------- messages, safety logic
def test_quaternion_to_yaw_round_trip():
    for yaw in (-3.0, -1.2, 0.0, 0.7, 2.9):
        pose = pose_from_transform(transform_message([1.0, -2.0, yaw], 12.5))
        assert np.allclose(pose, [1.0, -2.0, yaw])
    # a quarter turn about z: (x, y, z, w) = (0, 0, sin 45, cos 45)
    assert yaw_from_quaternion(0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)) == pytest.approx(math.pi / 2)
    assert np.all(np.isnan(pose_from_transform({"transform": {}})))


def test_command_filter_clamps_rate_limits_and_zeroes_nan():
    limits, safety = LimitsConfig(), SafetyConfig(max_linear_acceleration=1.0, max_angular_acceleration=2.0)
    f = CommandFilter(limits, safety, dt=0.1)
    assert np.allclose(f([float("nan"), 0.3]), [0.0, 0.0])
    assert np.allclose(f([5.0, 9.0]), [0.1, 0.2])           # rate limited from rest
    for _ in range(20):
        u = f([5.0, 9.0])
    assert np.allclose(u, [limits.v_max, limits.omega_max])   # then clamped to the limits
    assert np.allclose(f([0.0, 0.0]), [limits.v_max - 0.2, limits.omega_max - 0.2])  # braking 2 m/s^2
    assert np.allclose(f([float("inf"), 0.0]), [limits.v_max - 0.4, limits.omega_max - 0.4])


def test_the_rate_box_is_what_the_command_filter_passes_unchanged():
    """``rate_box`` against the rate limit's rule: v changes by at most dv_up when its size
    grows (from rest either way), else by dv_down; omega by dw. The filter passes a command
    inside the box unchanged, and clips one outside to it."""
    f = CommandFilter(LimitsConfig(v_min=-0.5), SafetyConfig(), dt=0.1)
    rng = np.random.default_rng(3)
    for previous in rng.uniform([-0.5, -0.5], [0.5, 0.5], (50, 2)).tolist() + [[0.0, 0.0]]:
        lower, upper = f.rate_box(previous)
        for command in rng.uniform([-0.5, -0.5], [0.5, 0.5], (20, 2)):
            v0, w0 = previous
            speeding_up = abs(command[0]) > abs(v0) and command[0] * v0 >= 0.0
            dv = f.dv_up if speeding_up else f.dv_down
            rule = [np.clip(command[0], v0 - dv, v0 + dv), np.clip(command[1], w0 - f.dw, w0 + f.dw)]
            assert np.allclose(np.clip(command, lower, upper), rule)
            f.previous = np.array(previous)
            assert np.allclose(f(command), rule)


@pytest.mark.parametrize("solver", ["sqp-rti", "snopt"])
def test_plans_start_with_the_command_the_safety_filter_lets_through(crossing, solver):
    """game.plan_rate_limits: a solved tick's u_0 is within what the filter's rate limits pass
    after the command it applied last, so from rest the robots get the commands the game
    planned; without it the filter cuts the first ones (a plan the robots do not follow)."""
    crossing.game.solver = solver
    crossing.prefilter.top_k = 1
    crossing.simulation.time_limit = 1.5

    def largest_cut(plan_rate_limits: bool) -> float:
        crossing.game.plan_rate_limits = plan_rate_limits
        result = simulate(crossing)
        assert result.safety_stops == (0, 0)
        filters = [CommandFilter(crossing.limits, crossing.safety, crossing.control.dt) for _ in crossing.agents]
        planned = (result.diagnostics["solved"] > 0.5) & (result.diagnostics["goal_turns"] == 0)
        cuts = [np.abs(np.array([f(u) for f, u in zip(filters, commands)]) - commands).max()
                for commands in result.commands]
        assert planned.sum() >= 10
        return max(c for c, p in zip(cuts, planned) if p)

    assert largest_cut(True) < 1e-6
    assert largest_cut(False) > 0.05


def test_pose_fault_flags_nan_and_impossible_jumps():
    s = SafetyConfig(max_pose_speed=3.0, pose_jump_margin=0.1)
    here = np.array([0.0, 0.0, 0.0])
    assert pose_fault(np.array([0.3, 0.0, 0.0]), here, 0.1, s) == Fault.NONE
    assert pose_fault(np.array([0.5, 0.0, 0.0]), here, 0.1, s) == Fault.POSE_JUMP
    assert pose_fault(np.array([np.nan, 0.0, 0.0]), here, 0.1, s) == Fault.INVALID_POSE


def test_proximity_stop_only_blocks_driving_towards_a_near_agent():
    robot = np.array([0.0, 0.0, 0.0])  # facing +x
    assert blocks_forward_motion(robot, np.array([[0.8, 0.2, 0.0]]), 0.9)
    assert not blocks_forward_motion(robot, np.array([[-0.5, 0.0, 0.0]]), 0.9)  # behind
    assert not blocks_forward_motion(robot, np.array([[1.2, 0.0, 0.0]]), 0.9)   # far enough
    assert not blocks_forward_motion(robot, np.zeros((0, 3)), 0.9)


def test_a_robot_may_drive_away_from_a_walker_who_walks_at_it_but_not_into_one_who_stands():
    """The proximity stop against an agent we don't command (issue 16): standing still, the
    walker ahead-left walking across the robot's way would pass 0.47 m from it within the
    check time; driving on and turning right keeps it farther, so the command goes through.
    The same command towards a person standing ahead is stopped, and so is driving at a
    walker who walks head-on at the robot (as close either way: no drive-away)."""
    def fresh():
        f = RobotSafetyFilter(LimitsConfig(), SafetyConfig(), 0.1, collision_distance=0.7)
        f.filter.previous = np.array([0.5, -0.5])  # already driving: no rate limit in the way
        return f

    robot, drive = np.array([0.0, 0.0, 0.0]), np.array([0.5, -0.5])
    walker = (np.array([[0.15, 0.85]]), np.array([[0.0, -0.4]]))   # 0.86 m, ahead, walking at it
    f = fresh()
    assert np.allclose(f(drive, robot, np.zeros((0, 3)), walker), drive) and f.last_stop == ""
    person = (np.array([[0.8, -0.2]]), np.zeros((1, 2)))            # 0.82 m ahead, standing
    f = fresh()
    assert f(drive, robot, np.zeros((0, 3)), person)[0] == 0.0 and f.last_stop == "proximity"
    f = fresh()  # a robot (not predicted) ahead keeps the plain proximity stop
    assert f(drive, robot, np.array([[0.15, 0.85, 0.0]]), None)[0] == 0.0
    for walker in ((np.array([[0.8, 0.0]]), np.array([[-0.8, 0.0]])),     # head-on: as close either way
                   (np.array([[0.6, 0.6]]), np.array([[0.0, -0.6]]))):    # crossing where it drives to
        f = fresh()
        assert f(np.array([0.5, 0.0]), robot, np.zeros((0, 3)), walker)[0] == 0.0 and f.last_stop == "proximity"


def test_robot_facing_a_person_closer_than_stop_distance_gets_no_forward_speed(lab):
    scenario, rig = lab
    rig.inject_pose("R1", [0.1, 1.2, 0.0])   # 0.8 m from the standing person, facing them
    rig.inject_pose("H", [0.9, 1.2, 3.0])
    rig.bodies["H"].script = None
    with JackalFleet(scenario) as fleet, Ticker(fleet, command=(0.5, 0.3)):
        fleet.connect()
        fleet.start()
        time.sleep(0.5)
        sent = rig.commands(R1_CMD)
        assert sent and all(r.v == 0.0 for r in sent) and sent[-1].omega > 0.0  # may turn
        assert fleet.counters["proximity_stops"] > 0 and fleet.fault == Fault.NONE
        assert any(r.v > 0.0 for r in rig.commands(R2_CMD))                   # R2 is clear


def test_fleet_predicts_the_person_at_the_velocity_of_their_vicon_poses(lab):
    """The fleet's last guard gets the diagram filter's prediction of the observed person:
    their position and the velocity of their VICON poses (a person walking at 0.4 m/s, -80 deg),
    and the robots' poses apart."""
    from drake_homogame.config import ScriptedConfig

    scenario, rig = lab
    heading = math.radians(-80.0)
    rig.inject_pose("H", [2.5, 2.5, heading])  # far from both robots: nothing stops them
    rig.bodies["H"].script = ScriptedConfig(
        waypoints=[[2.5 + 4 * math.cos(heading), 2.5 + 4 * math.sin(heading)]], speed=0.4)
    seen = []

    class Recording(RobotSafetyFilter):
        def __call__(self, command, pose, others, predicted=None):
            seen.append((others.copy(), predicted, rig.pose("R2"), rig.pose("H")))
            return super().__call__(command, pose, others, predicted)

    with JackalFleet(scenario) as fleet:
        fleet.agents["R1"].filter.__class__ = Recording
        with Ticker(fleet, command=(0.2, 0.0)):
            fleet.connect()
            fleet.start()
            time.sleep(1.5)
    others, (positions, velocities), r2, h = seen[-1]
    assert others.shape == (1, 3) and np.allclose(others[0, :2], r2[:2], atol=0.1)
    assert np.allclose(positions[0], h[:2], atol=0.1)
    assert np.allclose(velocities[0], 0.4 * np.array([math.cos(heading), math.sin(heading)]), atol=0.1)


def test_plant_section_errors_name_the_field():
    base = LAB.read_text()
    with pytest.raises(ScenarioError, match=r"plant.agents: no entry for agent 'H'"):
        load_scenario_text(base.replace("    - {name: H, vicon_topic: /vicon/helmet/helmet}\n", ""))
    with pytest.raises(ScenarioError, match=r"plant.agents\[0\].vicon_topic: .*'vicon/jackal1'"):
        load_scenario_text(base.replace("vicon_topic: /vicon/jackal1/jackal1", "vicon_topic: vicon/jackal1"))
    with pytest.raises(ScenarioError, match=r"plant.port: must be 1..65535, got 0"):
        load_scenario_text(base.replace("  port: 9090", "  port: 0"))


def test_no_server_is_a_one_line_fleet_error():
    scenario = load_scenario(LAB)
    scenario.plant.host, scenario.plant.port, scenario.plant.connect_timeout = "127.0.0.1", 1, 1.0
    with pytest.raises(FleetError, match=r"no rosbridge server at ws://127.0.0.1:1"):
        JackalFleet(scenario).connect()


# ---------------------------------------------------------------- the diagram
def test_simulated_and_hardware_diagrams_export_the_same_ports():
    scenario = load_scenario(LAB)
    hardware = build_diagram(scenario, fleet=JackalFleet(scenario))  # not connected: built only
    scenario.plant = None
    sim = build_diagram(scenario)

    def exported(d):
        return [(d.get_output_port(i).get_name(), d.get_output_port(i).size())
                for i in range(d.num_output_ports())]

    assert exported(sim.diagram) == exported(hardware.diagram)
    assert [name for name, _ in exported(sim.diagram)] == list(EXPORTED_OUTPUTS)
    for s_robot, h_robot in zip(sim.robots, hardware.robots):
        assert isinstance(h_robot, JackalInterface) and s_robot.get_name() == h_robot.get_name()
        for ports in ("input", "output"):
            def names(r):
                n = getattr(r, f"num_{ports}_ports")()
                return [(getattr(r, f"get_{ports}_port")(i).get_name(),
                         getattr(r, f"get_{ports}_port")(i).size()) for i in range(n)]
            assert names(s_robot) == names(h_robot)


def test_homotopy_game_drives_two_jackals_over_rosbridge_around_an_observed_person(lab, tmp_path):
    scenario, rig = lab
    result = run_on_jackals(scenario, tmp_path / "run.mcap")
    metrics = compute_metrics(result)
    assert result.termination == "goals reached"
    reached = {a["name"]: a["reached"] for a in metrics["agents"]}
    assert reached["R1"] and reached["R2"]
    assert metrics["collisions"] == 0 and metrics["success"]
    for name in ("R1", "R2"):  # the robots really are at their goals, in the lab's physics
        goal = next(a.goal for a in scenario.agents if a.name == name)
        assert np.hypot(*(rig.pose(name)[:2] - goal)) < 0.3
    # the person was observed and played, but never commanded
    assert {r.topic for r in rig.received} == {R1_CMD, R2_CMD}
    assert rig.pose("H")[:2] == pytest.approx([0.9, 1.2], abs=0.15)
    log = read_mcap(tmp_path / "run.mcap")
    assert {"/R1/vicon", "/H/vicon", "/R1/cmd_vel", "/game/homotopy", "/faults"} <= set(log)
    assert any(m["classes"]["R1"]["H"] in ("CW", "CCW", "S") for m in log["/game/homotopy"])
    assert log["/faults"][-1]["name"] == "SHUTDOWN"
    assert rig.commands(R1_CMD)[-1].v == 0.0 and rig.commands(R2_CMD)[-1].v == 0.0


def test_rehearsal_with_a_person_walking_through_the_crossing_then_standing_by_a_path(tmp_path):
    """The person (observed only, predicted at constant velocity) walks through the middle of
    the crossing, then stands 1.3 m beside R1's path: both robots still reach their goals."""
    scenario = load_scenario(LAB)
    person = next(a for a in scenario.agents if a.name == "H")
    person.scripted.waypoints = [[0.2, 0.2], [-0.9, -1.3]]
    person.scripted.speed = 0.35
    rig = FakeJackalLab.from_scenario(scenario)
    scenario.plant.host, scenario.plant.port = "127.0.0.1", rig.start()
    try:
        result = run_on_jackals(scenario, tmp_path / "run.mcap")
        metrics = compute_metrics(result)
        assert result.termination == "goals reached" and metrics["success"]
        assert metrics["collisions"] == 0 and metrics["min_walker_distance"] >= 0.7
        assert rig.pose("H")[:2] == pytest.approx([-0.9, -1.3], abs=0.15)   # it walked its script
    finally:
        rig.stop()


# ---------------------------------------------------------------- faults
def test_silent_vicon_subject_zeroes_commands_within_0_3_s_and_latches(lab):
    scenario, rig = lab
    with JackalFleet(scenario) as fleet, Ticker(fleet):
        fleet.connect()
        fleet.start()
        wait_for(lambda: rig.commands(R1_CMD) and rig.commands(R1_CMD)[-1].v > 0.05)
        silenced = time.time()
        rig.silence("H")
        time.sleep(0.6)
        after = rig.commands(R1_CMD, since=silenced)
        first_zero = next(r.wall_time for r in after if r.v == 0.0 and r.omega == 0.0)
        assert first_zero - silenced <= 0.3
        assert all(r.v == 0.0 for r in after if r.wall_time >= first_zero)
        assert fleet.fault == Fault.STALE_POSE and fleet.status("R1")[2] == 0.0
        assert fleet.rearm()[0] is False                   # still silent: refused
        rig.silence("H", False)
        time.sleep(0.1)
        assert fleet.fault == Fault.STALE_POSE             # latched until re-armed
        assert fleet.rearm()[0] is True
        resumed = time.time()
        time.sleep(0.4)
        assert any(r.v > 0.0 for r in rig.commands(R1_CMD, since=resumed))


def test_server_restart_sends_no_stale_commands_after_reconnect(lab):
    scenario, rig = lab
    with JackalFleet(scenario) as fleet, Ticker(fleet):
        fleet.connect()
        fleet.start()
        wait_for(lambda: rig.connections_made == 1 and len(rig.commands(R1_CMD)) > 5)
        rig.restart(downtime=0.5)
        back = time.time()
        wait_for(lambda: rig.connections_made == 2 and fleet.link_up, timeout=10.0)
        time.sleep(1.5)  # roslibpy re-subscribes 1 s after reconnecting
        after = rig.commands(R1_CMD, since=back)
        assert after, "commands resume after the reconnect"
        assert all(r.v == 0.0 and r.omega == 0.0 for r in after)   # zeros only: latched
        assert fleet.fault == Fault.LINK_LOST and fleet.counters["withheld_disconnected"] > 0
        wait_for(lambda: fleet.status("H")[0] < 0.1)
        assert fleet.rearm()[0]
        rearmed = time.time()
        time.sleep(0.4)
        assert any(r.v > 0.0 for r in rig.commands(R1_CMD, since=rearmed))


@pytest.mark.parametrize("pose, fault", [([np.nan, 0.0, 0.0], Fault.INVALID_POSE),
                                         ([3.0, 3.0, 0.0], Fault.POSE_JUMP)])
def test_nan_or_jumping_pose_latches_a_fault(lab, pose, fault):
    scenario, rig = lab
    with JackalFleet(scenario) as fleet, Ticker(fleet):
        fleet.connect()
        fleet.start()
        time.sleep(0.3)
        injected = time.time()
        rig.inject_pose("R2", pose)
        wait_for(lambda: fleet.fault == fault, timeout=1.0)
        time.sleep(0.3)
        after = rig.commands(R2_CMD, since=injected)
        assert after and after[-1].v == 0.0 and fleet.status("R2")[3] == float(fault)
        assert np.all(np.isfinite(fleet.pose("R2")))


def test_watchdog_sends_zeros_when_the_simulator_stalls(lab):
    scenario, rig = lab
    with JackalFleet(scenario) as fleet:
        fleet.connect()
        builder = DiagramBuilder()
        for name in ("R1", "R2", "H"):
            robot = builder.AddNamedSystem(name, JackalInterface(fleet, name, scenario.control.dt))
            source = builder.AddSystem(ConstantVectorSource([0.4, 0.0]))
            builder.Connect(source.get_output_port(), robot.GetInputPort("command"))
        simulator = Simulator(builder.Build())
        simulator.set_target_realtime_rate(1.0)
        fleet.start()
        simulator.AdvanceTo(1.0)
        stalled = time.time()
        assert rig.commands(R1_CMD)[-1].v > 0.0
        time.sleep(0.8)   # the Simulator does not advance
        zeros = [r for r in rig.commands(R1_CMD, since=stalled) if r.v == 0.0]
        assert zeros and zeros[0].wall_time - stalled <= (fleet.safety.watchdog_periods + 2) * fleet.dt
        assert fleet.status("R1")[3] == float(Fault.STALLED) and fleet.fault == Fault.NONE
        resumed = time.time()
        simulator.AdvanceTo(1.5)   # ticks again: not latched, motion resumes
        wait_for(lambda: any(r.v > 0.0 for r in rig.commands(R1_CMD, since=resumed)), timeout=1.0)
        assert fleet.status("R1")[3] == 0.0


def test_ctrl_c_sends_zeros_and_finishes_the_mcap_file(lab, tmp_path):
    scenario, rig = lab
    done = threading.Event()

    def press_ctrl_c():  # once the robots have had 2 s of commands, as an operator would
        while not done.is_set():
            if len(rig.commands(R1_CMD)) >= 20:
                _thread.interrupt_main()
                return
            time.sleep(0.01)

    # A process started in the background of a non-interactive shell inherits SIGINT ignored,
    # and then interrupt_main does nothing: give this test Python's own Ctrl-C handler.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    threading.Thread(target=press_ctrl_c, daemon=True).start()
    try:
        result = run_on_jackals(scenario, tmp_path / "run.mcap")
    finally:
        done.set()
        signal.signal(signal.SIGINT, previous)
    # (sim time, not wall time: on a loaded machine the ticks fall behind the commands)
    assert result.termination == "interrupted" and 0.5 < result.sim_time < 4.0
    assert max(r.v for r in rig.commands(R1_CMD)) > 0.0
    assert rig.commands(R1_CMD)[-1].v == 0.0 and rig.commands(R2_CMD)[-1].v == 0.0
    log = read_mcap(tmp_path / "run.mcap")
    assert len(log["/R1/pose"]) >= 15 and log["/faults"][-1]["name"] == "SHUTDOWN"


class ExplodingGame(BaselineGame):
    """The baseline game, until its 10th tick raises."""

    ticks = 0

    def step(self, *args):
        self.ticks += 1
        if self.ticks == 10:
            raise RuntimeError("solver blew up")
        return super().step(*args)


def test_exception_sends_zeros_and_finishes_the_mcap_file(lab, tmp_path):
    scenario, rig = lab
    scenario.controller = "baseline"
    controller = PotentialGameMpc(ExplodingGame(scenario), scenario.control.dt)
    with pytest.raises(RuntimeError, match="solver blew up"):
        run_on_jackals(scenario, tmp_path / "run.mcap", controller=controller)
    assert rig.commands(R1_CMD)[-1].v == 0.0 and rig.commands(R2_CMD)[-1].v == 0.0
    log = read_mcap(tmp_path / "run.mcap")
    assert log["/R1/pose"] and log["/faults"][-1]["name"] == "SHUTDOWN"


def test_cli_reports_a_missing_server_and_a_bad_plant_option_in_one_line(capsys, tmp_path):
    from drake_homogame.cli import main

    assert main(["run", str(LAB), "--plant", "127.0.0.1:1", "--out", str(tmp_path / "run")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("homogame: error: plant: no rosbridge server at ws://127.0.0.1:1")
    assert not (tmp_path / "run" / "run.mcap").exists()  # no robot driven, no empty log
    assert main(["run", str(LAB), "--plant", "nowhere", "--out", str(tmp_path / "run")]) == 2
    assert "--plant: expected HOST:PORT, got 'nowhere'" in capsys.readouterr().err


def test_a_hardware_scenario_simulates_without_the_opt_in(capsys, tmp_path):
    """The plant points at a loopback port that listens: without --hardware nothing connects."""
    import socket

    from drake_homogame.cli import main

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        server.setblocking(False)
        port = server.getsockname()[1]
        text = LAB.read_text().replace("host: 192.168.131.1", "host: 127.0.0.1").replace(
            "port: 9090", f"port: {port}")
        assert f"port: {port}" in text and "192.168" not in text.split("plant:")[1]
        lab = tmp_path / "lab.yaml"
        lab.write_text(text)
        assert main(["run", str(lab), "--out", str(tmp_path / "run"), "--set", "simulation.time_limit=1"]) == 0
        with pytest.raises(BlockingIOError):
            server.accept()
    err = capsys.readouterr().err
    assert "has a plant section: simulating it (--hardware drives the robots" in err
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["sim_time"] == pytest.approx(1.0, abs=0.11)
    assert not (tmp_path / "run" / "run.mcap").exists()


def test_the_rig_starts_every_run_from_the_scenario_starts(tmp_path):
    """A second rehearsal against the same rig starts where the scenario says, not where the
    first run left the robots; a dropped link (server restart) keeps the poses."""
    scenario = load_scenario(LAB)
    scenario.simulation.time_limit = 2.0
    with FakeJackalLab.from_scenario(scenario, fresh_sessions=True) as rig:
        scenario.plant.host, scenario.plant.port = "127.0.0.1", rig.port
        for run in range(2):
            result = run_on_jackals(scenario, tmp_path / f"run{run}.mcap")
            assert np.hypot(*(result.states[0, 0, :2] - scenario.agents[0].start[:2])) < 0.05
            assert np.hypot(*(result.states[-1, 0, :2] - scenario.agents[0].start[:2])) > 0.3
            wait_for(lambda: rig._session_over)
        assert rig.sessions == 2


def test_sigusr1_re_arms_after_the_cause_is_fixed(lab):
    import os

    from drake_homogame.hardware.fleet import operator_rearm

    scenario, rig = lab
    with JackalFleet(scenario) as fleet, Ticker(fleet):
        fleet.connect()
        fleet.start()
        restore = operator_rearm(fleet)
        try:
            rig.silence("H")
            wait_for(lambda: fleet.fault == Fault.STALE_POSE, timeout=1.0)
            rig.silence("H", False)
            time.sleep(0.1)
            os.kill(os.getpid(), signal.SIGUSR1)   # what `kill -USR1 <pid>` does
            wait_for(lambda: fleet.fault == Fault.NONE, timeout=1.0)
        finally:
            restore()
