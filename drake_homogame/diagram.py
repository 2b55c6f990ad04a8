"""Scenario -> Drake Diagram, and simulation. The one place that wires ports.

    robots' ``state`` ──► joint_state_mux ──► controller ``joint_state``
                                     ├──► predictor ``velocities`` ──► controller, planner
                                     └──► planner ──► controller ``plan`` (homotopy game)
    controller ``plan_prediction`` ──► planner (the players' last plan)
    controller ``command`` ──► safety_filter ──► command_demux ──► each robot's ``command``
                                 (a scripted agent's robot takes its ScriptedAgent's command)
    robots' ``status`` ──► plant_status_mux
    joint state, commands, controller diagnostics ──► VectorLogSinks at dt
    the same, the planner's plan and the controller's plan_prediction ──► McapLogger and
                                 MeshcatRunVisualizer (TickObservers), when asked for

A robot is a ``UnicycleRobot`` (simulation) or a ``JackalInterface`` (hardware, when a
``JackalFleet`` is given); both have the ports ``command``, ``state`` and ``status``, and
the diagram exports ``joint_state``, ``command``, ``diagnostics`` and ``plant_status``
either way, so the controller part is the same.
"""

from __future__ import annotations

import dataclasses as dc
import time
from pathlib import Path
from typing import Optional

import numpy as np
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, Multiplexer

from . import interrupt
from .config import Scenario
from .dynamics import INPUT_SIZE, STATE_SIZE
from .game.baseline import BaselineGame
from .game.homotopy_game import HomotopyGame
from .systems import PotentialGameMpc, ScriptedAgent, UnicycleRobot
from .systems.nh_orca import NhOrcaController
from .systems.planner import HomotopyPlanner
from .systems.predictor import AgentPredictor
from .systems.safety_filter import SafetyFilter
from .systems.robot import STATUS_SIZE

CONTROLLER_NAME = "controller"


def make_game(scenario: Scenario):
    """The game object of the scenario's controller."""
    factories = {"baseline": BaselineGame, "homotopy": HomotopyGame}
    return factories[scenario.controller](scenario)


def make_controller_system(scenario: Scenario):
    """The controller LeafSystem for ``scenario.controller``; ports joint_state -> command."""
    if scenario.controller == "nh-orca":
        return NhOrcaController(scenario)
    return PotentialGameMpc(make_game(scenario), scenario.control.dt)


@dc.dataclass
class DiagramHandles:
    """The systems of a built diagram that a caller reads after simulating."""

    diagram: Diagram
    controller: object
    robots: list
    state_logger: object
    command_logger: object
    diagnostics_logger: object
    stops_logger: object = None   # the SafetyFilter's stops (None: no filter)


EXPORTED_OUTPUTS = ("joint_state", "command", "diagnostics", "plant_status")


def make_robot_system(scenario: Scenario, n: int, fleet=None):
    """Agent n's plant: a simulated UnicycleRobot, or its JackalInterface on ``fleet``."""
    agent = scenario.agents[n]
    if fleet is None:
        return UnicycleRobot(agent.start)
    from .systems.jackal import JackalInterface
    return JackalInterface(fleet, agent.name, scenario.control.dt)


def worker_pool(controller):
    """The game's worker processes (``game.parallel_candidates``; a ``CandidateSolver``), or None."""
    return getattr(getattr(controller, "game", None), "solver", None)


def close_workers(handles: DiagramHandles) -> None:
    """Stop the controller's worker processes (``simulate`` does it for a diagram it built)."""
    pool = worker_pool(handles.controller)
    if pool is not None:
        pool.close()


def build_diagram(scenario: Scenario, controller=None, fleet=None, log=None, scene=None) -> DiagramHandles:
    """Wire robots, scripted agents, the controller and loggers for ``scenario``.

    ``fleet`` (a connected ``hardware.fleet.JackalFleet``) puts the real robots in place of
    the simulated ones; ``log`` (an ``McapRunLog``) adds an ``McapLogger``, ``scene`` (a
    ``meshcat_view.RunScene``) a ``MeshcatRunVisualizer``."""
    N, dt = scenario.num_agents, scenario.control.dt
    builder = DiagramBuilder()
    # first: its unrestricted update (``PotentialGameMpc``, a game that starts ahead) runs
    # before the planner's at the same instant, in the order the systems were added
    controller = builder.AddNamedSystem(
        CONTROLLER_NAME, controller if controller is not None else make_controller_system(scenario))
    mux = builder.AddNamedSystem("joint_state_mux", Multiplexer([STATE_SIZE] * N))
    demux = builder.AddNamedSystem("command_demux", Demultiplexer([INPUT_SIZE] * N))
    builder.Connect(mux.get_output_port(0), controller.GetInputPort("joint_state"))
    predictor = builder.AddNamedSystem("predictor", AgentPredictor(scenario))
    builder.Connect(mux.get_output_port(0), predictor.GetInputPort("joint_state"))
    applied = controller.GetOutputPort("command")   # what the plants get
    safety = None
    if scenario.safety_settings().enabled:  # the same filter before simulated and real robots
        safety = builder.AddNamedSystem("safety_filter", SafetyFilter(scenario))
        builder.Connect(applied, safety.GetInputPort("command"))
        builder.Connect(mux.get_output_port(0), safety.GetInputPort("joint_state"))
        builder.Connect(predictor.GetOutputPort("velocities"), safety.GetInputPort("velocities"))
        applied = safety.GetOutputPort("command")
        if controller.HasInputPort("applied_command"):  # plans start from what the robots get
            builder.Connect(applied, controller.GetInputPort("applied_command"))
    builder.Connect(applied, demux.get_input_port(0))
    planner = None
    if controller.HasInputPort("velocities"):
        builder.Connect(predictor.GetOutputPort("velocities"), controller.GetInputPort("velocities"))
    if controller.HasInputPort("plan"):
        # the planner shares the game's worker processes (Algorithm 1 per agent on them)
        planner = builder.AddNamedSystem("planner", HomotopyPlanner(scenario, worker_pool(controller)))
        builder.Connect(mux.get_output_port(0), planner.GetInputPort("joint_state"))
        builder.Connect(planner.GetOutputPort("plan"), controller.GetInputPort("plan"))
        builder.Connect(predictor.GetOutputPort("velocities"), planner.GetInputPort("velocities"))
        if controller.HasOutputPort("plan_prediction"):
            builder.Connect(controller.GetOutputPort("plan_prediction"),
                            planner.GetInputPort("plan_prediction"))
    status_mux = builder.AddNamedSystem("plant_status_mux", Multiplexer([STATUS_SIZE] * N))
    robots = []
    for n, agent in enumerate(scenario.agents):
        robot = builder.AddNamedSystem(agent.name, make_robot_system(scenario, n, fleet))
        robots.append(robot)
        builder.Connect(robot.GetOutputPort("state"), mux.get_input_port(n))
        builder.Connect(robot.GetOutputPort("status"), status_mux.get_input_port(n))
        if agent.scripted is not None:
            script = builder.AddNamedSystem(
                f"{agent.name}_script", ScriptedAgent(agent.scripted, scenario.limits, dt))
            builder.Connect(robot.GetOutputPort("state"), script.GetInputPort("state"))
            builder.Connect(script.GetOutputPort("command"), robot.GetInputPort("command"))
        else:
            builder.Connect(demux.get_output_port(n), robot.GetInputPort("command"))
    state_logger = LogVectorOutput(mux.get_output_port(0), builder, dt)
    state_logger.set_name("state_logger")
    command_logger = LogVectorOutput(controller.GetOutputPort("command"), builder, dt)
    command_logger.set_name("command_logger")
    diagnostics_logger = LogVectorOutput(controller.GetOutputPort("diagnostics"), builder, dt)
    diagnostics_logger.set_name("diagnostics_logger")
    stops_logger = None
    if safety is not None:
        stops_logger = LogVectorOutput(safety.GetOutputPort("stops"), builder, dt)
        stops_logger.set_name("safety_stops_logger")
    outputs = dict(zip(EXPORTED_OUTPUTS, (
        mux.get_output_port(0), applied,
        controller.GetOutputPort("diagnostics"), status_mux.get_output_port(0))))
    for name, port in outputs.items():
        builder.ExportOutput(port, name)
    observed = dict(outputs)  # what the TickObservers may read
    if planner is not None:
        observed["plan"] = planner.GetOutputPort("plan")
    if controller.HasOutputPort("plan_prediction"):
        observed["plan_prediction"] = controller.GetOutputPort("plan_prediction")
    observers = []
    if log is not None:
        from .systems.mcap_logger import McapLogger
        observers.append(("mcap_logger", McapLogger(scenario, controller.diagnostic_fields, log)))
    if scene is not None:
        from .systems.meshcat_visualizer import MeshcatRunVisualizer
        observers.append(("meshcat_visualizer", MeshcatRunVisualizer(
            scenario, controller.diagnostic_fields, scene)))
    for name, system in observers:
        system = builder.AddNamedSystem(name, system)
        for port_name, port in observed.items():
            if system.HasInputPort(port_name):
                builder.Connect(port, system.GetInputPort(port_name))
    diagram = builder.Build()
    diagram.set_name(f"homogame_{scenario.controller}")
    return DiagramHandles(diagram, controller, robots, state_logger, command_logger,
                          diagnostics_logger, stops_logger)


@dc.dataclass
class SimulationResult:
    """Trajectories, commands and per-tick controller diagnostics of one run."""

    scenario: Scenario
    controller: str
    times: np.ndarray         # (S,)
    states: np.ndarray        # (S, N, 3)
    command_times: np.ndarray  # (C,)
    commands: np.ndarray      # (C, N, 2): what the controller output (scripted agents ignore it)
    diagnostics: dict         # field -> (C,) per tick
    wall_time: float
    sim_time: float
    termination: str = "time limit"  # or "goals reached", "interrupted" (Ctrl-C)
    safety_stops: tuple = (0, 0)     # the SafetyFilter's proximity and predicted stops
    name: str = ""                   # the scenario's name (its file's stem), for titles


def goals_reached(scenario: Scenario, joint_state: np.ndarray) -> bool:
    """Every agent the game drives (``Scenario.game_driven``) within goal tolerance."""
    tol = scenario.simulation.goal_tolerance
    for n, (agent, driven) in enumerate(zip(scenario.agents, scenario.game_driven())):
        if driven and np.hypot(*(joint_state[3 * n:3 * n + 2] - agent.goal)) > tol:
            return False
    return True


def simulate(scenario: Scenario, handles: Optional[DiagramHandles] = None,
             realtime_rate: float = 0.0) -> SimulationResult:
    """Advance the Simulator until every agent is at its goal or the time limit passes.

    Ctrl-C ends the run at the next step (``termination == "interrupted"``, ``interrupt``)
    and keeps what was logged.
    ``realtime_rate`` > 0 paces the Simulator against the wall clock (hardware: 1). A diagram
    built here has its worker processes stopped at the end (``close_workers``)."""
    if handles is None:
        handles = build_diagram(scenario)
        try:
            return simulate(scenario, handles, realtime_rate)
        finally:
            close_workers(handles)
    diagram = handles.diagram
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(scenario.simulation.integrator_accuracy)
    if realtime_rate > 0:
        simulator.set_target_realtime_rate(realtime_rate)
    mux = diagram.GetSubsystemByName("joint_state_mux")

    def monitor(root_context):
        if interrupt.requested():
            return EventStatus.ReachedTermination(diagram, "interrupted")
        x = mux.get_output_port(0).Eval(mux.GetMyContextFromRoot(root_context))
        if goals_reached(scenario, x):
            return EventStatus.ReachedTermination(diagram, "all agents reached their goals")
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    start = time.perf_counter()
    simulator.Initialize()
    with interrupt.sigint_requests_stop():
        try:
            status = simulator.AdvanceTo(scenario.simulation.time_limit)
            reached = status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
            termination = "goals reached" if reached else "time limit"
        except KeyboardInterrupt:
            termination = "interrupted"
        if interrupt.requested():
            termination = "interrupted"
    wall = time.perf_counter() - start
    context = simulator.get_context()
    N = scenario.num_agents

    def log(logger):
        data = logger.FindLog(context)
        return data.sample_times().copy(), data.data().T.copy()

    times, states = log(handles.state_logger)
    # The last instant, if the loggers' period did not land on it.
    final = mux.get_output_port(0).Eval(mux.GetMyContextFromRoot(context))
    if len(times) == 0 or context.get_time() > times[-1] + 1e-9:
        times = np.append(times, context.get_time())
        states = np.vstack([states, final]) if len(states) else final[None]
    ctimes, commands = log(handles.command_logger)
    _, diag = log(handles.diagnostics_logger)
    # A logger samples at t the controller state before that instant's tick: the sample at
    # t = 0 is the initial state and the one at t + dt holds the tick of t. Stamp each tick's
    # command and diagnostics with the tick's own time.
    ctimes, commands, diag = ctimes[1:] - scenario.control.dt, commands[1:], diag[1:]
    fields = handles.controller.diagnostic_fields
    stops = (0, 0)
    if handles.stops_logger is not None:
        _, logged = log(handles.stops_logger)
        final_stops = diagram.GetSubsystemByName("safety_filter").GetOutputPort("stops").Eval(
            diagram.GetSubsystemByName("safety_filter").GetMyContextFromRoot(context))
        stops = tuple(int(v) for v in (final_stops if len(final_stops) else logged[-1]))
    return SimulationResult(
        scenario=scenario, controller=scenario.controller, times=times,
        states=states.reshape(len(times), N, STATE_SIZE), command_times=ctimes,
        commands=commands.reshape(len(ctimes), N, INPUT_SIZE),
        diagnostics={f: diag[:, m] for m, f in enumerate(fields)},
        wall_time=wall, sim_time=float(context.get_time()), termination=termination,
        safety_stops=stops)


def run_on_jackals(scenario: Scenario, log_path: str | Path, controller=None, scene=None) -> SimulationResult:
    """The scenario on the real robots of ``scenario.plant``, in real time.

    Connects (``JackalFleet.connect``: raises FleetError when the server or a VICON subject
    is missing), builds the hardware diagram with an MCAP log at ``log_path``, arms and runs.
    However the run ends (goals, time limit, Ctrl-C, an exception) every robot gets zeros and
    the MCAP file is finished (a failed connection leaves none). While it runs, SIGUSR1
    (``kill -USR1 PID``) or Enter on the terminal re-arms after a latched fault. ``scene``
    (a ``meshcat_view.RunScene``) shows the run in Meshcat."""
    from .hardware.fleet import JackalFleet, operator_rearm
    from .mcap_log import McapRunLog

    connected = False
    try:
        with McapRunLog(log_path) as log, JackalFleet(scenario, log=log) as fleet:
            fleet.connect()
            connected = True
            handles = build_diagram(scenario, controller=controller, fleet=fleet, log=log, scene=scene)
            restore = operator_rearm(fleet)
            try:
                fleet.start()
                return simulate(scenario, handles, realtime_rate=scenario.plant.realtime_rate)
            finally:
                restore()
                close_workers(handles)
    finally:
        if not connected:  # no robot was driven: leave no empty log behind
            Path(log_path).unlink(missing_ok=True)


def run_scenario(scenario: Scenario, out: Optional[Path] = None, mcap: Optional[Path] = None,
                 hardware: bool = False, scene=None, realtime_rate: float = 0.0) -> SimulationResult:
    """Simulate; with ``hardware=True`` drive the robots of the scenario's ``plant`` instead
    (its MCAP log goes to ``out / plant.log``). ``mcap`` also logs a simulation, ``scene`` (a
    ``meshcat_view.RunScene``) shows it in Meshcat, ``realtime_rate`` > 0 paces it. Real
    robots move only on that explicit request: a scenario with a plant section simulates
    otherwise."""
    if hardware:
        if scenario.plant is None:
            raise ValueError("run_scenario(hardware=True): the scenario has no plant section")
        log = Path(scenario.plant.log)
        return run_on_jackals(scenario, log if log.is_absolute() or out is None else out / log,
                              scene=scene)
    if scenario.plant is not None:
        import copy
        scenario = copy.copy(scenario)
        scenario.plant = None
    from contextlib import nullcontext

    from .mcap_log import McapRunLog
    with McapRunLog(mcap) if mcap is not None else nullcontext() as log:
        handles = build_diagram(scenario, log=log, scene=scene)
        try:
            return simulate(scenario, handles, realtime_rate)
        finally:
            close_workers(handles)
