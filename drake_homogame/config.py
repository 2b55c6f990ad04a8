"""Scenario configuration: typed dataclasses with the paper's defaults, YAML loading, validation.

Every parameter of the paper (DESIGN.md section 4) lives here once. A scenario file that
holds only an ``agents`` list is valid; every other section takes these defaults.

Loading goes through ``pydrake.common.yaml.yaml_load_typed``. Before that, the raw YAML is
walked against the schema so that a bad file gets a one-line error that names the field
(``agents[1].stat``) and the value, instead of a traceback.
"""


import dataclasses as dc
import math
import re
import typing
from pathlib import Path
from typing import List, Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from .prediction import PREDICTION_MODES

CONTROLLERS = ("homotopy", "baseline", "nh-orca")
RECOVERY_RAMPS = ("unicycle", "top-speed")  # game.recovery_ramp (game/ocp.py recovery_ramps)
FALLBACKS = ("brake", "nh-orca")  # game.fallback: a tick with no solution and no safe plan to replay
SOLVERS = ("snopt", "ipopt", "sqp-rti")
RTI_QP_SOLVERS = ("piqp", "osqp")
SELECTIONS = ("arrival", "potential")      # homotopy.selection: ours, the paper's
PLANNER_OTHERS = ("predicted", "snapshot")  # planner.others: ours, the paper's
MAX_NEIGHBOURS = 20  # planner.neighbours: 3^20 partial classes per node still index in int64


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message is one line naming the field and value."""


@dc.dataclass
class ScriptedConfig:
    """An "irrational" agent (DESIGN.md section 5): follows its waypoints, ignores everyone.

    ``waits`` [s]: how long it stands at each waypoint (missing entries: 0); ``turn_rate``
    [rad/s]: its largest turn rate (None: the scenario's omega limits; a person turns faster
    than a robot)."""

    waypoints: list[list[float]] = dc.field(default_factory=list)
    speed: float = 0.4
    waits: List[float] = dc.field(default_factory=list)
    turn_rate: Optional[float] = None


@dc.dataclass
class AgentConfig:
    """One agent: start pose [x, y, theta] and goal position [x, y]. ``prediction``: how the
    controllers predict it when we don't command it (scripted, or observed only on hardware);
    None: the scenario's ``prediction.mode``."""

    name: str = ""
    start: List[float] = dc.field(default_factory=list)
    goal: List[float] = dc.field(default_factory=list)
    scripted: Optional[ScriptedConfig] = None
    prediction: Optional[str] = None


@dc.dataclass
class PredictionConfig:
    """How the agents we don't command (scripted in simulation, observed only on hardware)
    are predicted (``prediction.py``, DESIGN.md section 9).

    ``mode``: ``constant-velocity`` (their velocity estimated from the last observed poses:
    finite differences low-pass filtered with weight ``velocity_filter`` on the newest, capped
    at ``max_speed``), ``stationary``, or ``player`` (the paper: a player of the game, with a
    reference to its YAML goal, so the equilibrium has it yield). A predicted agent is data of
    the games' OCPs: every robot keeps ``game.min_distance`` plus ``margin_growth`` per second
    ahead from its predicted positions (and with g_h the homotopy constraint too), and the
    planner and prefilter see it where it will be. The planner's predictions stand still after
    ``hold_after`` seconds.
    """

    mode: str = "constant-velocity"
    velocity_filter: float = 0.5
    max_speed: float = 1.5
    margin_growth: float = 0.1
    hold_after: float = 4.0


@dc.dataclass
class LimitsConfig:
    """Actuator bounds u_L <= u <= u_U of the unicycle (paper section V)."""

    v_min: float = 0.0
    v_max: float = 0.55
    omega_min: float = -0.5
    omega_max: float = 0.5

    def bounds(self) -> tuple:
        """(u_L, u_U): the lower and upper bound of a command (v, omega), as arrays."""
        return np.array([self.v_min, self.omega_min]), np.array([self.v_max, self.omega_max])


@dc.dataclass
class ControlConfig:
    """Receding-horizon timing: step Delta, horizon T, reference speed v_ref.

    v_ref is unstated in the paper; 0.5 m/s keeps the reference just inside v_max so the
    tracking term never asks for more than the bounds allow.
    """

    dt: float = 0.1
    horizon: int = 40
    v_ref: float = 0.5


@dc.dataclass
class WeightsConfig:
    """Cost weights of eq. (potential_nom): w_x, w_y, w_v, w_omega and terminal w_T.

    The paper does not state w_T; we use w_T = w_x = 100 on the terminal position.
    """

    w_x: float = 100.0
    w_y: float = 100.0
    w_v: float = 1.0
    w_omega: float = 30.0
    w_terminal: float = 100.0


@dc.dataclass
class GameConfig:
    """Solver settings of the potential-game OCP.

    ``solver``: ``sqp-rti`` (the default since issue 15: the real-time mode, within ~2 % of
    SNOPT's Table I and 10-50x faster a tick), ``snopt`` or ``ipopt`` (the converged NLP).

    ``min_distance`` is the baseline game's pairwise separation (eq. potential_BASE).
    SNOPT's tolerances are loosened from its defaults (DESIGN.md section 7: 5x faster).
    Optimality 1e-2 would halve the homotopy game's time again, but makes the baseline game
    fail most ticks on the default crossing, so both games keep 1e-3.

    ``replay_tolerance`` [m]: on a tick whose solves all fail, the previous plan's next
    control is applied only if the rest of that plan, rolled out from the current states,
    keeps every pair of game-driven agents within that of the game's separation (1 m; a pair
    already closer: no closer than now); otherwise ``fallback``: ``nh-orca`` (the default
    since issue 16) applies NH-ORCA's step for the players (``orca`` settings; a robot that
    a walker would reach within ``min_distance`` in 2 s if it stood gets
    ``mpc.clearance_escape`` instead), ``brake``
    (the paper preset's) brakes (``game/mpc.py``). With ``nh-orca``, while the homotopy
    game's deadlock watch keeps its free candidate out, no class is feasible and the free
    candidate's plan is the jam itself (its players short of their goals average under
    0.1 m/s), NH-ORCA's step drives at once (no replay of the jammed plan, no retries).

    ``recovery_ramp``: how fast a pair of players already closer than its margin is asked to
    get back to it (``game/ocp.py`` ``coupling_margins``; predicted agents keep ``top-speed``).
    ``unicycle`` (the default since issue 17): what the robots can gain by turning away at
    the turn-rate bound and driving (the less able of the pair's), so robots that face each
    other (v_min = 0) are asked only to hold their distance, and standing still stays
    feasible for each such pair; ``top-speed`` (before):
    v_max dt per step whatever the headings, infeasible for such a pair (every solve fails
    until the fallback moves them).

    ``plan_rate_limits`` (issue 16, off by default: measured, not kept; README "What the
    safety filter costs without walkers"): with the safety filter on, a plan's first control
    u_0 is kept within what the filter's rate limits pass after the command it applied last
    (``mpc.first_control_box``), so the plan starts with the command the robots get.

    ``solver: sqp-rti`` (``game/sqp_rti.py``) solves one QP per tick instead: ``rti_*`` set the
    QP iterations per tick, the L1 slack penalty, the QP solver's tolerance and iteration cap,
    the largest nonlinear constraint violation a step may leave, and the QP solver (``piqp``,
    or ``osqp``). Three QP iterations per tick and candidate: on Table I (100 crossings)
    one iteration timed out in 6 (steps failing the nonlinear check tick after tick), two in
    1 (as SNOPT) with completion +2.4 % against SNOPT, three in none, path -1.0 % and
    completion +1.3 %. ``parallel_candidates`` worker processes solve the homotopy game's candidates
    beside the calling process (``game/parallel.py``; 0: one after the other), and plan the
    agents (Algorithm 1) for the planner. Real-time settings (issue 8): ``rti_screen_distance``
    leaves coupling rows inactive by more than that [m] out of the QP (1.0 instead of 1.5:
    ~20 % less time a tick at N = 6 and the same Table I, but in the stress runs 3 timeouts
    in 300 instead of 0 and 1.6x the fallback ticks; 0.5 tripled them); ``rti_min_contraction``
    gives a candidate up for this tick once a step shrinks its violation by less than that
    factor, and ``rti_give_up_violation`` once a step leaves it above that [m] (at N = 6,
    15 % fewer QPs a tick; few candidates that far off pass within the tick's three steps);
    a failed candidate's class gets ``rti_retry_steps`` steps from its last iterate at the
    next tick (0: restart it from its references). ``rti_row_stride`` (issue 17): a players' coupling
    row more than 0.2 m clear of its bound at the linearization point (and that far from the
    pair's stages that are not) is in the QP only at every stride-th stage (k = 1, 1 + s, ...,
    and k = T); the check after the step still covers every stage (1: every stage, the
    paper's problem; 3, the default, about halves the game's time a tick at N = 10-12).
    ``rti_fine_stages`` and ``rti_tail_step`` (issue 17): the QP has a stage on every step up
    to k = rti_fine_stages, then on every tail_step-th (``sqp_rti.qp_stage_times``; the tail's
    controls held that many steps); the plan it returns, and the check, are on every step
    (tail_step 1: the paper's problem; 2 after 10, the default: 25 QP stages, not 40).
    """

    solver: str = "sqp-rti"
    min_distance: float = 1.0
    major_iterations_limit: int = 200
    iterations_limit: int = 10000
    major_optimality_tolerance: float = 1e-3
    major_feasibility_tolerance: float = 1e-3
    ipopt_max_iter: int = 500
    ipopt_tol: float = 1e-4
    rti_iterations: int = 3
    rti_slack_penalty: float = 1e4
    rti_qp_tolerance: float = 1e-4
    rti_qp_max_iter: int = 4000
    rti_violation_tolerance: float = 0.05
    rti_qp_solver: str = "piqp"
    parallel_candidates: int = 0
    rti_early_exit: bool = True
    rti_screen_distance: float = 1.5
    rti_row_stride: int = 3
    rti_fine_stages: int = 10
    rti_tail_step: int = 2
    rti_min_contraction: float = 0.5
    rti_give_up_violation: float = 1.0
    replay_tolerance: float = 0.1
    rti_retry_steps: int = 1
    fallback: str = "nh-orca"
    recovery_ramp: str = "unicycle"
    plan_rate_limits: bool = False


@dc.dataclass
class HomotopyConfig:
    """Homotopy-enforcing constraints g_h (beta_o, r_o, epsilon) and the switching penalty
    lambda_pen of eq. (lambda_penalty).

    ``selection``: how the game picks among the solved candidates. ``potential`` (the paper):
    the lowest Phi_h + lambda, each candidate's tracking cost against its own references, so
    a long detour that is easy to track can beat a short path that needs a brief wait.
    ``arrival`` (ours): the lowest estimated arrival time summed over the agents
    (``homotopy_game.arrival_times``: the first step of the solved plan at the goal, else the
    horizon plus the rest of the candidate path from the plan's end at v_ref), plus
    ``lambda_time`` seconds per agent that leaves its still-available class (the switching
    penalty of eq. lambda_penalty, in seconds).

    ``free_candidate`` (ours; the paper has none): one more candidate beside Pi_top, the
    baseline game's own tick (its straight references from the starts, the 1 m distance
    constraints instead of g_h), its class the one its solution realizes. Selected when no
    homotopy candidate does better, so choosing a class is never forced on the agents. Its
    deadlocks (the baseline game's) are watched: once a player short of its goal has stood
    still for ``stall_time`` seconds under it with a plan that keeps it standing (twice as
    long with a plan that drives on), it stays out for as long again.

    ``conflict_delay`` (ours, with ``arrival``): the estimate past the horizon also counts
    the crossings of the candidate's continuations (``homotopy_game.conflict_delay``: per
    pair that would come closer than beta_o r_o, the time one of the two needs to let the
    other by) where they link ``conflict_min`` robots or more, and those coming closer than
    that to a predicted agent's predicted position, whatever the group (they do not yield;
    issue 16). Without it straight lines
    that all cross in the middle just past the horizon score as free flow, and at N = 10 the
    free candidate led run after run into the jam (issue 17). A crossing of two or three is
    the game's to resolve: counting every crossing, classes won at N = 3 on crossings the
    free candidate gets through in a second (Table I +2.05 % against the baseline, 100
    seeds; at N = 4 -1.6 %, at N = 5 -3.9 % on 26 seeds).

    ``solve_budget`` (ours; 0, the default: no cap): at most this many of Pi_top's
    candidates solved a tick, besides the free candidate: the one of the class applied last
    tick (if it is among them), then the others in the prefilter's order. A bound on the
    tick (issue 17), not the method: the candidates left out are not compared. With 2 the
    game's tick halves at N = 10-16, but 4 of 50 stress runs at N = 10 time out; with 3 it
    is a fifth lower and 2 of 50 time out (README, Table II).

    ``lambda_enter`` (ours, with ``arrival``): seconds of estimated arrival, summed over the
    agents, by which a homotopy candidate must beat the free candidate to replace it (once;
    back to the free candidate costs ``lambda_time``). The estimate past the horizon is free
    flow along the candidate's path, optimistic for a class taken while the crossing is still
    forming: with ``lambda_time`` there, classes taken on a fraction of a second's promise
    alternated and turned the robots back and forth (issue 15).

    ``retry_failed``: when every candidate failed from its warm start, solve them again from
    their references before falling back, as the baseline game does with its one solve
    (before issue 15 the homotopy game did not).

    ``goal_turn`` (ours): a player short of its goal, facing more than
    ``homotopy_game.ALIGNED`` away from where it is going (its goal within reach over the
    horizon, v_max T dt; farther, its reference at the horizon's end along the selected
    candidate's path), that has stood for ``stall_time`` under a plan that stands too, turns
    in place toward it. The OCP's 4 s horizon is myopic there: turning round costs more
    effort (w_omega) than the few tracking steps it wins, so staying 0.2 m short is its
    optimum, and at v = 0 turning does not move the robot, so the gradient does not even ask
    for it (SQP-RTI, warm-started from a standing plan, stays there wherever it is).

    ``nearest_warm_start`` (ours): a candidate whose joint class had no plan at the last tick
    is warm-started from the plan of the nearest class that had one (fewest pairs passing the
    other way; ``HomotopyGame._cached``; a class that differs only in pairs one of the two
    leaves out is the same class), and solved from its references only if that solve fails.
    Before, it started from its references: at N = 12 the top K change nearly every tick, so
    every homotopy candidate started cold, and SQP-RTI's few steps from the references plan a
    slow start (u_0 about 0.1 m/s where the converged plan drives at 0.4): applied tick after
    tick, the robots crawled for the first 10 s (README, Table II).

    ``roundabout`` (ours, with ``game.fallback: nh-orca``): when the deadlock watch has kept
    the free candidate out, no class is feasible and the free plan keeps standing at least
    ``roundabout_min`` players that would circulate, the jam becomes a roundabout round its
    centre for up to ``roundabout_time`` seconds (``HomotopyGame._roundabout_tick``): they
    circulate counter-clockwise under NH-ORCA's steps, each until the way to its goal leads
    outward (``HomotopyGame._across``). Without it the jam gets single NH-ORCA steps between
    the game's ticks, which a ring of seven robots round an eighth never leaves (the game's
    plan from there stands: the unicycle linearized at v = 0 sees no way round). Smaller jams
    keep those steps, which measured faster there (README, "A jam becomes a roundabout").
    """

    beta_o: float = 1.0
    r_o: float = 1.0
    epsilon: float = 1e-6
    lambda_pen: float = 100.0
    selection: str = "arrival"
    lambda_time: float = 0.5
    lambda_enter: float = 2.0
    free_candidate: bool = True
    conflict_delay: bool = True
    conflict_min: int = 4
    solve_budget: int = 0
    stall_time: float = 2.0
    retry_failed: bool = True
    goal_turn: bool = True
    roundabout: bool = True
    nearest_warm_start: bool = True
    roundabout_min: int = 5
    roundabout_time: float = 20.0


@dc.dataclass
class OrcaConfig:
    """NH-ORCA baseline (paper section V): r_ORCA = 0.45 m, tracking error E = 0.05 m (so
    r_eff = 0.5 m), tracking time T_t = 0.5 s. Unstated, our choices: ORCA time horizon tau,
    neighbour search, the radius within which the preferred speed ramps down to the goal, and
    the size of the seeded random perturbation of preferred velocities that breaks symmetry."""

    radius: float = 0.45
    tracking_error: float = 0.05
    tracking_time: float = 0.5
    time_horizon: float = 3.0
    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    slow_radius: float = 0.5
    perturbation: float = 1e-3
    seed: int = 0


@dc.dataclass
class PlannerConfig:
    """Homotopy planner (Algorithm 1); the paper leaves these unstated, our choices:

    ``node_offset`` delta = 1.5 m (nodes beside each other agent), ``clearance`` r = 1.0 m
    (the disk every path clears: the games' 1 m separation), ``spline_smoothing`` S_sp = RMS
    deviation of the B-spline from the graph path [m], ``spline_degree`` D_sp = 3, and
    ``max_path_edges`` bounding the path enumeration. Paths are discretized at v_ref * dt.
    ``max_length_ratio`` drops classes whose path is longer than that many times the agent's
    shortest class (our addition: the game's cost measures tracking of a candidate's own
    reference, not its length, so without it a free 2x detour can win and is then kept by
    the switching penalty).

    ``others``: where agent i's planner places every other agent j. ``snapshot`` (the paper):
    a static disk where j is now. ``predicted`` (ours): where j will be when i, moving along
    its straight line at v_ref, comes closest to it (``prediction.encounter_points``; j
    predicted by its last selected plan, then straight to its goal), so an agent that will
    have crossed i's line by then does not block i's straight class.

    Local classes (ours, for large N): agent i's H-signature has entries only for its
    neighbourhood, the ``neighbours`` other agents nearest to i's straight line start -> goal
    as its planner places them (with ``others: predicted`` that distance is the predicted
    encounter distance of the pair), and of those only the ones within ``neighbour_radius``
    metres (0: no radius). Every other agent is still a disk the paths clear, and still in the
    game's collision constraints. With N - 1 <= ``neighbours`` and no radius the neighbourhood
    is every other agent (the paper's classes).
    """

    node_offset: float = 1.5
    clearance: float = 1.0
    spline_smoothing: float = 0.1
    spline_degree: int = 3
    max_path_edges: int = 6
    max_length_ratio: float = 1.5
    others: str = "predicted"
    neighbours: int = 7
    neighbour_radius: float = 0.0


@dc.dataclass
class PrefilterConfig:
    """Heuristic prefilter (Algorithm 2): P, lambda_L, lambda_P, lambda_S, d_th, and K.

    ``search``: ``exhaustive`` scores every combination (vectorized); ``branch-and-bound``
    finds the same top-K without enumerating them; ``auto`` switches to branch and bound when
    there are more than ``exhaustive_limit`` combinations.
    """

    resample_points: int = 40
    lambda_length: float = 1.0
    lambda_proximity: float = 2.0
    lambda_smooth: float = 1.0
    proximity_threshold: float = 1.5
    top_k: int = 4
    search: str = "auto"
    exhaustive_limit: int = 500000


@dc.dataclass
class SimulationConfig:
    """Simulation and metric settings (DESIGN.md section 5: collision = centre distance < 2 r)."""

    time_limit: float = 40.0
    goal_tolerance: float = 0.15
    robot_radius: float = 0.35
    integrator_accuracy: float = 1e-6


@dc.dataclass
class HardwareAgentConfig:
    """One agent on hardware: its VICON subject topic and, for a robot, its ``cmd_vel`` topic.

    An agent with an empty ``cmd_vel_topic`` is observed only (a tracked person): its pose is
    read and it is a player in the game, but no command is ever sent to it.
    """

    name: str = ""
    vicon_topic: str = ""      # geometry_msgs/TransformStamped, e.g. /vicon/jackal1/jackal1
    cmd_vel_topic: str = ""    # geometry_msgs/Twist, e.g. /j100_0001/cmd_vel; "" = observed only


@dc.dataclass
class SafetyConfig:
    """Safety (issue 7; in both plants since issue 16): command filtering, pose checks and
    watchdogs. The command filter (``hardware.safety.RobotSafetyFilter``) runs in the diagram
    between the controller and every plant, simulated or real (``enabled: false`` leaves it
    out of a simulation); the pose checks and the watchdog are the hardware fleet's.

    A pose older than ``pose_timeout``, a pose that moved faster than ``max_pose_speed`` since
    the previous one (plus ``pose_jump_margin`` for VICON noise), a NaN pose or a lost link
    latch a fault: zero commands at once and no motion until re-armed. ``watchdog_periods``
    control periods without a Simulator tick send zeros (not latched: motion resumes with
    the ticks). Commands are clamped to the limits and rate-limited per tick. A robot with
    another agent ahead of it closer than ``stop_distance`` (centre to centre; a collision is
    2 x robot_radius = 0.7 m) gets v = 0 at once, whatever the controller asks (it may turn).
    The same holds when the command, held for ``check_time`` seconds, would bring the robot
    closer than 2 x robot_radius + ``check_margin`` to an agent we don't command, predicted
    at its estimated velocity, while closing in on it. Such an agent ahead closer than
    ``stop_distance`` stops the robot unless the command keeps it 5 cm farther from them
    than standing still would (a robot may drive away from a walker who walks at it, not at
    one who would reach it either way). The fleet's last
    guard does the same, with the person's velocity from their VICON poses.
    """

    pose_timeout: float = 0.2
    max_pose_speed: float = 3.0
    pose_jump_margin: float = 0.1
    max_linear_acceleration: float = 1.0
    max_linear_deceleration: float = 2.0
    max_angular_acceleration: float = 2.0
    watchdog_periods: int = 3
    watchdog_rate: float = 50.0
    stop_distance: float = 0.9
    check_time: float = 1.0
    check_margin: float = 0.1
    enabled: bool = True


@dc.dataclass
class PlantConfig:
    """The real robots in place of the simulated ones (DESIGN.md section 8): a rosbridge v2
    server at ``host:port``, one entry per scenario agent. ``limits`` (default: the game's
    bounds) are what commands are clamped to. ``log`` is the MCAP file of the run, relative to
    the run's output directory."""

    host: str = "127.0.0.1"
    port: int = 9090
    agents: List[HardwareAgentConfig] = dc.field(default_factory=list)
    limits: Optional[LimitsConfig] = None
    safety: Optional[SafetyConfig] = None    # None: the scenario's ``safety`` section
    connect_timeout: float = 10.0
    reconnect_delay: float = 0.5
    realtime_rate: float = 1.0
    log: str = "run.mcap"


@dc.dataclass
class Scenario:
    """A whole scenario file."""

    agents: List[AgentConfig] = dc.field(default_factory=list)
    controller: str = "homotopy"
    control: ControlConfig = dc.field(default_factory=ControlConfig)
    limits: LimitsConfig = dc.field(default_factory=LimitsConfig)
    weights: WeightsConfig = dc.field(default_factory=WeightsConfig)
    game: GameConfig = dc.field(default_factory=GameConfig)
    homotopy: HomotopyConfig = dc.field(default_factory=HomotopyConfig)
    orca: OrcaConfig = dc.field(default_factory=OrcaConfig)
    planner: PlannerConfig = dc.field(default_factory=PlannerConfig)
    prefilter: PrefilterConfig = dc.field(default_factory=PrefilterConfig)
    simulation: SimulationConfig = dc.field(default_factory=SimulationConfig)
    prediction: PredictionConfig = dc.field(default_factory=PredictionConfig)
    safety: SafetyConfig = dc.field(default_factory=SafetyConfig)
    plant: Optional[PlantConfig] = None

    @property
    def num_agents(self) -> int:
        return len(self.agents)

    @property
    def agent_names(self) -> list[str]:
        return [a.name for a in self.agents]

    def game_driven(self) -> list[bool]:
        """Per agent: True when the game's command drives it (not scripted, not observed only
        on hardware). Only these agents must reach their goals."""
        observed = set()
        if self.plant is not None:
            observed = {a.name for a in self.plant.agents if not a.cmd_vel_topic}
        return [a.scripted is None and a.name not in observed for a in self.agents]

    def safety_settings(self) -> SafetyConfig:
        """The safety settings in force: ``plant.safety`` on hardware if given, else ``safety``."""
        if self.plant is not None and self.plant.safety is not None:
            return self.plant.safety
        return self.safety

    def prediction_modes(self) -> list[str]:
        """Per agent: ``"commanded"`` for an agent the game drives, else its prediction mode."""
        return ["commanded" if d else (a.prediction or self.prediction.mode)
                for a, d in zip(self.agents, self.game_driven())]

    def predicted(self) -> list[bool]:
        """Per agent: True when it is predicted (data of the games), not a player."""
        return [m not in ("commanded", "player") for m in self.prediction_modes()]


# --------------------------------------------------------------------------------------
# Schema walk: unknown keys and wrong shapes, with the field's path in the message.
# --------------------------------------------------------------------------------------


def _fmt(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _unwrap_optional(tp):
    if typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return tp, False


def sections_with_field(field: str, exclude: str = "") -> list[str]:
    """``section.field`` for every scenario section (but ``exclude``) that has ``field``:
    the "did you mean" of a field put in the wrong section."""
    found = []
    for section, tp in typing.get_type_hints(Scenario).items():
        tp = _unwrap_optional(tp)[0]
        if section != exclude and dc.is_dataclass(tp) and field in typing.get_type_hints(tp):
            found.append(f"{section}.{field}")
    return found


def _check_schema(data, tp, path: str) -> None:
    tp, optional = _unwrap_optional(tp)
    if data is None:
        if optional:
            return
        raise ScenarioError(f"{path}: a value is required, got null")
    if dc.is_dataclass(tp):
        if not isinstance(data, dict):
            raise ScenarioError(f"{path or 'scenario'}: expected a mapping, got {_fmt(data)}")
        hints = typing.get_type_hints(tp)
        for key, value in data.items():
            child = f"{path}.{key}" if path else str(key)
            if key not in hints:
                other = sections_with_field(key, exclude=path)
                hint = (f"did you mean {' or '.join(other)}?" if other and "." not in path and "[" not in path
                        else f"known: {', '.join(hints)}")
                raise ScenarioError(f"{child}: unknown field {key!r} ({hint})")
            _check_schema(value, hints[key], child)
        return
    origin = typing.get_origin(tp)
    if origin in (list, List):
        if not isinstance(data, list):
            raise ScenarioError(f"{path}: expected a list, got {_fmt(data)}")
        (item_tp,) = typing.get_args(tp)
        for n, item in enumerate(data):
            _check_schema(item, item_tp, f"{path}[{n}]")
        return
    if tp is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise ScenarioError(f"{path}: expected a number, got {_fmt(data)}")
        if not math.isfinite(data):
            raise ScenarioError(f"{path}: must be finite, got {data}")
        return
    if tp is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise ScenarioError(f"{path}: expected an integer, got {_fmt(data)}")
        return
    if tp is str:
        if not isinstance(data, str):
            raise ScenarioError(f"{path}: expected a string, got {_fmt(data)}")
        return
    if tp is bool:
        if not isinstance(data, bool):
            raise ScenarioError(f"{path}: expected true or false, got {_fmt(data)}")
        return


# --------------------------------------------------------------------------------------
# Semantic validation.
# --------------------------------------------------------------------------------------


def _require_positive(value, path: str) -> None:
    if not value > 0:
        raise ScenarioError(f"{path}: must be positive, got {value}")


def validate_scenario(scenario: Scenario) -> Scenario:
    """Check a loaded scenario; fill default agent names. Raises ScenarioError."""
    agents = scenario.agents
    if len(agents) < 2:
        raise ScenarioError(f"agents: need at least 2 agents, got {len(agents)}")
    for n, agent in enumerate(agents):
        where = f"agents[{n}]"
        if not agent.name:
            agent.name = f"R{n + 1}"
        if len(agent.start) != 3:
            raise ScenarioError(f"{where}.start: expected [x, y, theta], got {_fmt(agent.start)}")
        if len(agent.goal) != 2:
            raise ScenarioError(f"{where}.goal: expected [x, y], got {_fmt(agent.goal)}")
        for field in ("start", "goal"):
            for m, v in enumerate(getattr(agent, field)):
                if not math.isfinite(v):
                    raise ScenarioError(f"{where}.{field}[{m}]: must be finite, got {v}")
        if agent.prediction is not None and agent.prediction not in PREDICTION_MODES:
            raise ScenarioError(f"{where}.prediction: unknown {agent.prediction!r} "
                                f"(choose from {', '.join(PREDICTION_MODES)})")
        if agent.scripted is not None:
            script = agent.scripted
            _require_positive(script.speed, f"{where}.scripted.speed")
            if len(script.waits) > len(script.waypoints):
                raise ScenarioError(f"{where}.scripted.waits: {len(script.waits)} entries for "
                                    f"{len(script.waypoints)} waypoints")
            for m, w in enumerate(script.waits):
                if w < 0:
                    raise ScenarioError(f"{where}.scripted.waits[{m}]: must be non-negative, got {w}")
            if script.turn_rate is not None:
                _require_positive(script.turn_rate, f"{where}.scripted.turn_rate")
            if not script.waypoints:
                raise ScenarioError(f"{where}.scripted.waypoints: need at least one waypoint")
            for m, wp in enumerate(script.waypoints):
                if len(wp) != 2 or not all(math.isfinite(c) for c in wp):
                    raise ScenarioError(
                        f"{where}.scripted.waypoints[{m}]: expected finite [x, y], got {_fmt(wp)}"
                    )
    names = [a.name for a in agents]
    for n, name in enumerate(names):
        if name in names[:n]:
            raise ScenarioError(f"agents[{n}].name: duplicate name {name!r}")

    sim = scenario.simulation
    for field in ("time_limit", "goal_tolerance", "robot_radius", "integrator_accuracy"):
        _require_positive(getattr(sim, field), f"simulation.{field}")
    ctrl = scenario.control
    for field in ("dt", "horizon", "v_ref"):
        _require_positive(getattr(ctrl, field), f"control.{field}")
    lim = scenario.limits
    _require_positive(lim.v_max, "limits.v_max")
    if lim.v_min > lim.v_max:
        raise ScenarioError(f"limits.v_min: {lim.v_min} is above limits.v_max {lim.v_max}")
    if lim.omega_min > lim.omega_max:
        raise ScenarioError(
            f"limits.omega_min: {lim.omega_min} is above limits.omega_max {lim.omega_max}"
        )
    if ctrl.v_ref > lim.v_max:
        raise ScenarioError(f"control.v_ref: {ctrl.v_ref} is above limits.v_max {lim.v_max}")
    for field in dc.fields(WeightsConfig):
        value = getattr(scenario.weights, field.name)
        if value < 0:
            raise ScenarioError(f"weights.{field.name}: must be non-negative, got {value}")
    game = scenario.game
    if game.parallel_candidates < 0:
        raise ScenarioError(f"game.parallel_candidates: must be 0 or more, got {game.parallel_candidates}")
    if game.rti_fine_stages < 0:
        raise ScenarioError(f"game.rti_fine_stages: must be 0 or more, got {game.rti_fine_stages}")
    if game.rti_retry_steps < 0:
        raise ScenarioError(f"game.rti_retry_steps: must be 0 or more, got {game.rti_retry_steps}")
    if game.replay_tolerance < 0:
        raise ScenarioError(f"game.replay_tolerance: must be 0 or more, got {game.replay_tolerance}")
    if game.rti_qp_solver not in RTI_QP_SOLVERS:
        raise ScenarioError(f"game.rti_qp_solver: unknown QP solver {game.rti_qp_solver!r} "
                            f"(choose from {', '.join(RTI_QP_SOLVERS)})")
    if game.solver not in SOLVERS:
        raise ScenarioError(f"game.solver: unknown solver {game.solver!r} (choose from {', '.join(SOLVERS)})")
    if game.recovery_ramp not in RECOVERY_RAMPS:
        raise ScenarioError(f"game.recovery_ramp: unknown {game.recovery_ramp!r} (choose from {', '.join(RECOVERY_RAMPS)})")
    if game.fallback not in FALLBACKS:
        raise ScenarioError(f"game.fallback: unknown {game.fallback!r} (choose from {', '.join(FALLBACKS)})")
    for field in ("min_distance", "major_iterations_limit", "iterations_limit",
                  "major_optimality_tolerance", "major_feasibility_tolerance",
                  "ipopt_max_iter", "ipopt_tol", "rti_iterations", "rti_slack_penalty",
                  "rti_qp_tolerance", "rti_qp_max_iter", "rti_violation_tolerance",
                  "rti_screen_distance", "rti_min_contraction", "rti_give_up_violation",
                  "rti_row_stride", "rti_tail_step"):
        _require_positive(getattr(game, field), f"game.{field}")
    orca = scenario.orca
    for field in ("radius", "tracking_error", "tracking_time", "time_horizon", "neighbor_dist",
                  "max_neighbors", "slow_radius"):
        _require_positive(getattr(orca, field), f"orca.{field}")
    if orca.perturbation < 0:
        raise ScenarioError(f"orca.perturbation: must be non-negative, got {orca.perturbation}")
    hom = scenario.homotopy
    for field in ("beta_o", "r_o", "epsilon"):
        _require_positive(getattr(hom, field), f"homotopy.{field}")
    _require_positive(hom.stall_time, "homotopy.stall_time")
    _require_positive(hom.roundabout_time, "homotopy.roundabout_time")
    if hom.roundabout_min < 2:
        raise ScenarioError(f"homotopy.roundabout_min: must be 2 or more, got {hom.roundabout_min}")
    if hom.solve_budget < 0:
        raise ScenarioError(f"homotopy.solve_budget: must be 0 (no cap) or more, got {hom.solve_budget}")
    if hom.conflict_min < 2:
        raise ScenarioError(f"homotopy.conflict_min: must be 2 or more, got {hom.conflict_min}")
    for field in ("lambda_pen", "lambda_time", "lambda_enter"):
        if getattr(hom, field) < 0:
            raise ScenarioError(f"homotopy.{field}: must be non-negative, got {getattr(hom, field)}")
    if hom.selection not in SELECTIONS:
        raise ScenarioError(f"homotopy.selection: unknown {hom.selection!r} (choose from {', '.join(SELECTIONS)})")
    if scenario.planner.others not in PLANNER_OTHERS:
        raise ScenarioError(f"planner.others: unknown {scenario.planner.others!r} "
                            f"(choose from {', '.join(PLANNER_OTHERS)})")
    for field in ("node_offset", "clearance", "spline_degree", "max_path_edges"):
        _require_positive(getattr(scenario.planner, field), f"planner.{field}")
    if not 1 <= scenario.planner.neighbours <= MAX_NEIGHBOURS:
        raise ScenarioError(f"planner.neighbours: must be 1..{MAX_NEIGHBOURS}, got {scenario.planner.neighbours}")
    if not scenario.planner.neighbour_radius >= 0:
        raise ScenarioError(f"planner.neighbour_radius: must be non-negative (0: no radius), "
                            f"got {scenario.planner.neighbour_radius}")
    if scenario.planner.spline_smoothing < 0:
        raise ScenarioError(f"planner.spline_smoothing: must be non-negative, got {scenario.planner.spline_smoothing}")
    if scenario.planner.max_length_ratio < 1.0:
        raise ScenarioError(f"planner.max_length_ratio: must be at least 1, got {scenario.planner.max_length_ratio}")
    if scenario.planner.node_offset <= scenario.planner.clearance:
        raise ScenarioError(f"planner.node_offset: {scenario.planner.node_offset} must exceed "
                            f"planner.clearance {scenario.planner.clearance}")
    if not 1 <= scenario.planner.spline_degree <= 5:
        raise ScenarioError(f"planner.spline_degree: must be 1..5, got {scenario.planner.spline_degree}")
    pre = scenario.prefilter
    for field in ("resample_points", "proximity_threshold", "top_k"):
        _require_positive(getattr(pre, field), f"prefilter.{field}")
    if pre.search not in ("auto", "exhaustive", "branch-and-bound"):
        raise ScenarioError(f"prefilter.search: unknown {pre.search!r} (choose from auto, exhaustive, branch-and-bound)")
    _require_positive(pre.exhaustive_limit, "prefilter.exhaustive_limit")
    if pre.resample_points < 2:
        raise ScenarioError(f"prefilter.resample_points: need at least 2, got {pre.resample_points}")
    for field in ("lambda_length", "lambda_proximity", "lambda_smooth"):
        if getattr(pre, field) < 0:
            raise ScenarioError(f"prefilter.{field}: must be non-negative, got {getattr(pre, field)}")
    if scenario.controller not in CONTROLLERS:
        raise ScenarioError(
            f"controller: unknown controller {scenario.controller!r} (choose from {', '.join(CONTROLLERS)})"
        )

    pred = scenario.prediction
    if pred.mode not in PREDICTION_MODES:
        raise ScenarioError(f"prediction.mode: unknown {pred.mode!r} (choose from {', '.join(PREDICTION_MODES)})")
    if not 0.0 < pred.velocity_filter <= 1.0:
        raise ScenarioError(f"prediction.velocity_filter: must be in (0, 1], got {pred.velocity_filter}")
    _require_positive(pred.max_speed, "prediction.max_speed")
    for field in ("margin_growth", "hold_after"):
        if getattr(pred, field) < 0:
            raise ScenarioError(f"prediction.{field}: must be non-negative, got {getattr(pred, field)}")

    _validate_safety(scenario.safety, "safety")
    if scenario.plant is not None:
        _validate_plant(scenario)

    # Starts must be clear of each other, and goals of each other (2 x robot radius), else the
    # run begins or ends in a collision. A goal at another agent's start is allowed (a swap).
    clearance = 2.0 * sim.robot_radius
    for field, coords in (("start", lambda a: a.start[:2]), ("goal", lambda a: a.goal)):
        for n, agent in enumerate(agents):
            for m in range(n):
                d = math.dist(coords(agent), coords(agents[m]))
                if d < clearance:
                    raise ScenarioError(
                        f"agents[{n}].{field}: {_fmt(list(coords(agent)))} is {d:.2f} m from "
                        f"agents[{m}].{field}, closer than 2 x robot_radius = {clearance:.2f} m"
                    )
    for n, agent in enumerate(agents):
        if agent.scripted is None and math.dist(agent.start[:2], agent.goal) <= sim.goal_tolerance:
            raise ScenarioError(
                f"agents[{n}].goal: {_fmt(agent.goal)} equals its start {_fmt(agent.start[:2])}"
            )
    return scenario


def _validate_safety(safety: SafetyConfig, where: str) -> None:
    for field in dc.fields(SafetyConfig):
        if field.name != "enabled":
            _require_positive(getattr(safety, field.name), f"{where}.{field.name}")


def _validate_plant(scenario: Scenario) -> None:
    plant = scenario.plant
    if not plant.host:
        raise ScenarioError("plant.host: must not be empty")
    if not 1 <= plant.port <= 65535:
        raise ScenarioError(f"plant.port: must be 1..65535, got {plant.port}")
    for field in ("connect_timeout", "reconnect_delay", "realtime_rate"):
        _require_positive(getattr(plant, field), f"plant.{field}")
    if plant.safety is not None:
        _validate_safety(plant.safety, "plant.safety")
    if plant.limits is not None:
        lim = plant.limits
        if lim.v_min > lim.v_max or lim.omega_min > lim.omega_max:
            raise ScenarioError(f"plant.limits: a minimum is above its maximum in {_fmt(dc.asdict(lim))}")
    names = scenario.agent_names
    seen = []
    for n, entry in enumerate(plant.agents):
        where = f"plant.agents[{n}]"
        if entry.name not in names:
            raise ScenarioError(f"{where}.name: {entry.name!r} is not an agent of the scenario "
                                f"(agents: {', '.join(names)})")
        if entry.name in seen:
            raise ScenarioError(f"{where}.name: duplicate name {entry.name!r}")
        seen.append(entry.name)
        if not entry.vicon_topic.startswith("/"):
            raise ScenarioError(f"{where}.vicon_topic: expected a topic name like "
                                f"/vicon/<subject>/<subject>, got {entry.vicon_topic!r}")
        if entry.cmd_vel_topic and not entry.cmd_vel_topic.startswith("/"):
            raise ScenarioError(f"{where}.cmd_vel_topic: expected a topic name like "
                                f"/j100_0001/cmd_vel or \"\" (observed only), got {entry.cmd_vel_topic!r}")
    missing = [name for name in names if name not in seen]
    if missing:
        raise ScenarioError(f"plant.agents: no entry for agent {missing[0]!r} "
                            "(every agent needs its VICON topic)")
    if not any(e.cmd_vel_topic for e in plant.agents):
        raise ScenarioError("plant.agents: no agent has a cmd_vel_topic, nothing would move")


class _Yaml12Floats(yaml.SafeLoader):
    """PyYAML's safe loader, reading ``1e-3`` as a number as YAML 1.2 (and Drake's loader) do;
    YAML 1.1 wants a dot (``1.0e-3``) and reads ``1e-3`` as a string."""


_Yaml12Floats.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _load_yaml(text: str):
    return yaml.load(text, Loader=_Yaml12Floats)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def load_scenario_text(text: str, source: str = "<string>") -> Scenario:
    """Parse, check and load a scenario from YAML text. Raises ScenarioError."""
    try:
        raw = _load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or _one_line(exc)
        raise ScenarioError(f"{source}: malformed YAML{where}: {problem}") from None
    if raw is None:
        raise ScenarioError(f"{source}: the file is empty (a scenario needs at least an agents list, "
                            f"each with a start and a goal)")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a mapping at the top level, got {_fmt(raw)}")
    named = "" if source == "<string>" else f"{source}: "
    try:
        _check_schema(raw, Scenario, "")
        scenario = validate_scenario(yaml_load_typed(schema=Scenario, data=text))
    except ScenarioError as exc:
        raise ScenarioError(f"{named}{exc}") from None
    except Exception as exc:  # the schema walk should have caught it; keep it one line
        raise ScenarioError(f"{source}: {_one_line(exc)}") from None
    return scenario


REPO_DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"  # the shipped scenarios
DEFAULT_SCENARIO = "three_robot_crossing"


def shipped_file(spec: str, folders) -> Path:
    """``spec`` if it is a path that exists, else the file of that name (with or without
    .yaml) in the first of ``folders`` that has it, else ``Path(spec)`` (the caller reports it)."""
    path = Path(spec)
    if path.exists():
        return path
    for folder in folders:
        for candidate in (folder / spec, folder / f"{spec}.yaml"):
            if candidate.is_file():
                return candidate
    return path


def scenario_path(spec: str | None = None) -> Path:
    """A scenario file: ``spec``, or a name in the shipped ``diagrams/`` or
    ``diagrams/hardware/`` (``shipped_file``); None is the default scenario.
    ``load_scenario`` reports a name that is neither."""
    return shipped_file(spec or DEFAULT_SCENARIO, (REPO_DIAGRAMS, REPO_DIAGRAMS / "hardware"))


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file. Raises ScenarioError with a one-line message."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"scenario: no such file {str(path)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario: cannot read {str(path)!r}: {_one_line(exc)}") from None
    return load_scenario_text(text, source=str(path))


def apply_overrides(scenario: Scenario, assignments) -> Scenario:
    """Set ``section.field=value`` assignments (YAML values, e.g. ``game.rti_iterations=2``,
    ``game.solver=sqp-rti``) on a copy of ``scenario`` and validate it. Raises ScenarioError."""
    import copy

    scenario = copy.deepcopy(scenario)
    for text in assignments:
        path, sep, raw = text.partition("=")
        section, dot, field = path.strip().partition(".")
        if not sep or not dot or not field or "." in field:
            raise ScenarioError(f"--set: expected SECTION.FIELD=VALUE, got {text!r}")
        hints = typing.get_type_hints(Scenario)
        target = getattr(scenario, section, None) if section in hints else None
        if target is None or not dc.is_dataclass(target):
            known = ", ".join(k for k, t in hints.items() if dc.is_dataclass(_unwrap_optional(t)[0]))
            raise ScenarioError(f"--set {path}: unknown section {section!r} (known: {known})")
        try:
            value = _load_yaml(raw)
        except yaml.YAMLError:
            raise ScenarioError(f"--set {path}: cannot parse the value {raw!r}") from None
        field_type = typing.get_type_hints(type(target)).get(field)
        if field_type is None:
            other = sections_with_field(field, exclude=section)
            hint = (f"did you mean {' or '.join(other)}?" if other
                    else f"known: {', '.join(f.name for f in dc.fields(target))}")
            raise ScenarioError(f"--set {path}: unknown field {field!r} in {section} ({hint})")
        _check_schema(value, field_type, path)
        if field_type is float and isinstance(value, int):
            value = float(value)
        setattr(target, field, value)
    return validate_scenario(scenario)


def preset_assignments(path: str | Path) -> list[str]:
    """The ``SECTION.FIELD=VALUE`` assignments of a preset file: a mapping of sections to
    fields (``diagrams/presets/paper.yaml``), applied like ``--set`` (``apply_overrides``).
    Raises ScenarioError."""
    path = Path(path)
    try:
        raw = _load_yaml(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"--preset: no such file {str(path)!r}") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ScenarioError(f"--preset: cannot read {str(path)!r}: {_one_line(exc)}") from None
    if not isinstance(raw, dict) or not all(isinstance(v, dict) for v in raw.values()):
        raise ScenarioError(f"--preset {path}: expected a mapping of sections to fields, got {_fmt(raw)}")
    return [f"{section}.{field}={yaml.safe_dump(value, default_flow_style=True).strip().removesuffix('...').strip()}"
            for section, fields in raw.items() for field, value in fields.items()]


def scenario_to_yaml(scenario: Scenario) -> str:
    """The scenario as YAML text (every field, defaults included)."""
    return yaml.safe_dump(dc.asdict(scenario), sort_keys=False)
