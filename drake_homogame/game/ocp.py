"""The N-player potential-game OCP (paper eqs. potential_nom / potential_BASE) in MathematicalProgram.

Decision variables per agent i: states x^i_0..x^i_T and controls u^i_0..u^i_{T-1}
(multiple shooting). The potential Phi = sum_i J^i is quadratic and enters as one
``QuadraticCost`` per agent; the dynamics h = 0 (``dynamics.unicycle_step``) and the coupling
constraints are numpy callbacks over the whole horizon with analytic Jacobians and declared
sparsity (DESIGN.md section 7). The program is built once per problem size; each tick only the
initial state bounds, the cost coefficients and the references inside the callbacks change.

Coupling constraints, for k = 1..T (x_0 is fixed, so a constraint at k = 0 could only make an
already-violated start infeasible). When a pair is already closer than the margin (an
irrational agent cut in, or tracking error), the margin demanded at step k ramps back from
the current distance, min(margin, d_0 + max(ramp_k - 0.02, 0)), so the problem stays feasible
instead of failing every tick until the pair separates (``coupling_margins``; by default the
ramp is what the unicycles can gain by turning away, and a pair that cannot is asked to hold):

* ``"distance"`` (baseline, eq. potential_BASE): ||p^i_k - p^j_k||^2 >= d_min^2 for i < j.
* ``"homotopy"`` (eq. potential_nom, g_h^{ij}): for every ordered pair i != j,
  A = (p^j_k - tau^i_k) / (||p^j_k - tau^i_k|| + eps),  g = A.(p^i_k - p^j_k) + beta_o r_o A.A <= 0,
  which is (A)^T x^i_k - b^{ij}_k with b = A^T (x^j_k - beta_o r_o A).
"""

from __future__ import annotations

import dataclasses as dc
import time
from typing import Callable

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import (
    IpoptSolver,
    MathematicalProgram,
    SnoptSolver,
    SolutionResult,
    SolverOptions,
)

from ..config import ControlConfig, GameConfig, LimitsConfig, WeightsConfig
from ..dynamics import INPUT_SIZE, STATE_SIZE, unicycle_step, unicycle_step_with_jacobians, wrap_angle

COUPLINGS = ("distance", "homotopy")
PAIR_HOMOTOPY, PAIR_DISTANCE, PAIR_DROPPED = 0, 1, 2  # what stands for g_h^{ij} (``pair_modes``)


def pair_modes(pairs, absent) -> np.ndarray:
    """Per ordered pair (i, j) of the homotopy game, what its rows are (local classes):
    ``absent`` (N, N) bool, True where j is outside i's neighbourhood (no entry in i's
    H-signature). A present pair has g_h^{ij}; an absent one has no g_h row: it is dropped when
    g_h^{ji} is there (that keeps the two beta_o r_o apart), and when both are absent the pair
    keeps the baseline's distance ||p_i - p_j|| >= margin once, on (i, j) with i < j."""
    modes = np.full(len(pairs), PAIR_HOMOTOPY)
    if absent is None:
        return modes
    for n, (i, j) in enumerate(pairs):
        if absent[i][j]:
            modes[n] = PAIR_DISTANCE if (absent[j][i] and i < j) else PAIR_DROPPED
    return modes


@dc.dataclass(frozen=True)
class OcpSolution:
    """One solve: states (N, T+1, 3), controls (N, T, 2), potential value and solver status."""

    success: bool
    status: int
    cost: float
    states: np.ndarray
    commands: np.ndarray
    solve_time: float
    solver: str
    intrusion: float = 0.0   # how far [m] the plan comes inside its margin from a predicted agent
    score_parts: tuple = ()  # the homotopy game's arrival score, where it was solved (``arrival_score_parts``)


def _is_identity(m: np.ndarray) -> bool:
    return m.shape[0] == m.shape[1] and np.count_nonzero(m) == m.shape[0] and bool(
        np.all(m.diagonal() == 1.0))


def _numpy_constraint(value_and_jacobian: Callable, n_out: int, n_in: int,
                      rows: np.ndarray, cols: np.ndarray) -> Callable:
    """Wrap value_and_jacobian(z) -> (values, jacobian entries at (rows, cols)) for Drake.

    Drake passes doubles or AutoDiffXd; for AutoDiff we chain our analytic Jacobian with the
    incoming gradient (the identity, for the solvers used here).
    """
    jac = np.zeros((n_out, n_in))

    def evaluate(z):
        if z.dtype != object:
            return value_and_jacobian(np.asarray(z, dtype=float))[0]
        zv = ExtractValue(z).reshape(-1)
        dz = ExtractGradient(z)
        values, entries = value_and_jacobian(zv)
        jac[rows, cols] = entries
        grad = jac if _is_identity(dz) else jac @ dz
        return InitializeAutoDiff(values, grad).reshape(-1)

    return evaluate


def _dynamics_callback(horizon: int, dt: float):
    """Residuals x_{k+1} - f(x_k, u_k), k = 0..T-1, over z = [x_0..x_T, u_0..u_{T-1}]."""
    T = horizon
    nx = STATE_SIZE * (T + 1)
    n_in = nx + INPUT_SIZE * T
    rows, cols = [], []
    for k in range(T):
        for r in range(3):
            row = 3 * k + r
            rows.append(row); cols.append(3 * (k + 1) + r)          # +I on x_{k+1}
            for c in range(3):
                rows.append(row); cols.append(3 * k + c)            # -df/dx on x_k
            for c in range(2):
                rows.append(row); cols.append(nx + 2 * k + c)       # -df/du on u_k
    rows = np.array(rows); cols = np.array(cols)

    def value_and_jacobian(z):
        X = z[:nx].reshape(T + 1, 3)
        U = z[nx:].reshape(T, 2)
        nxt, jx, ju = unicycle_step_with_jacobians(X[:-1], U, dt)
        residual = (X[1:] - nxt).reshape(-1)
        entries = np.empty((T, 3, 6))
        entries[:, :, 0] = 1.0
        entries[:, :, 1:4] = -jx
        entries[:, :, 4:6] = -ju
        return residual, entries.reshape(-1)

    return _numpy_constraint(value_and_jacobian, 3 * T, n_in, rows, cols), rows, cols


def _pair_pattern(horizon: int):
    """Sparsity of a per-k pair constraint over z = [p^i_1..p^i_T, p^j_1..p^j_T]."""
    T = horizon
    k = np.repeat(np.arange(T), 4)
    offs = np.tile(np.array([0, 1, 2 * T, 2 * T + 1]), T)
    return k, 2 * k + offs


def distance_constraint_values(p_i: np.ndarray, p_j: np.ndarray):
    """g_b: ||p^i_k - p^j_k||^2 for arrays of positions (..., T, 2) (leading axes: pairs);
    returns (g, dg/dp_i, dg/dp_j)."""
    e = p_i - p_j
    return np.einsum("...j,...j->...", e, e), 2 * e, -2 * e


RECOVERY_SLACK = 0.02  # m: the recovery ramp starts this far under the current distance
STANDING_TOLERANCE = 1e-4  # m: a pair that cannot gain ground may close in by this a tick (SNOPT
# declared a pair held at exactly its distance infeasible, from any guess; 0.1 mm a tick is 1 mm/s)


def separation_gain(heading: np.ndarray, away: np.ndarray, limits, dt: float, T: int) -> np.ndarray:
    """(..., T): how far a unicycle heading ``heading`` (...,) can get along the unit vectors
    ``away`` (..., 2) by step k = 1..T: turning towards them at the turn-rate bound (the
    smaller of the two directions': a cautious gain) and driving
    (forward at v_max, or backward at -v_min) only while that gains ground; the heading of
    step s is taken at its middle (``dynamics.unicycle_step``'s arc). Facing away it is
    v_max dt k; facing the other way with v_min = 0, nothing until it has turned past 90 deg."""
    alpha = np.abs(wrap_angle(np.arctan2(away[..., 1], away[..., 0]) - heading))
    turned = max(min(limits.omega_max, -limits.omega_min), 0.0) * dt * (np.arange(T) + 0.5)
    ahead = np.cos(np.maximum(alpha[..., None] - turned, 0.0)).clip(0.0)
    behind = np.cos(np.maximum(np.pi - alpha[..., None] - turned, 0.0)).clip(0.0)
    return dt * np.maximum(limits.v_max * np.cumsum(ahead, -1), max(-limits.v_min, 0.0) * np.cumsum(behind, -1))


def recovery_ramps(ramp: str, limits, dt: float, T: int):
    """``game.recovery_ramp`` as a function (heading (...,), away (..., 2)) -> (..., T): the
    ground one agent is asked to make up along ``away`` by step k. ``unicycle``:
    ``separation_gain``; ``top-speed`` (before issue 17): v_max dt k whatever the heading."""
    if ramp == "top-speed":
        return lambda heading, away: np.broadcast_to(limits.v_max * dt * np.arange(1, T + 1),
                                                     np.shape(heading) + (T,))
    return lambda heading, away: separation_gain(heading, away, limits, dt, T)


def _recovered(distance: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """The margin ramping back from ``distance`` by ``gain`` (RECOVERY_SLACK under it), never
    more than STANDING_TOLERANCE below it: a pair that cannot gain ground is asked to hold it,
    not let to creep closer tick after tick (each tick starts from the distance it came to)."""
    return distance + np.maximum(gain - RECOVERY_SLACK, -STANDING_TOLERANCE)


def coupling_margins(x_init: np.ndarray, pairs, full_margin: float, ramp, horizon: int) -> list:
    """Per pair, the margin at k = 1..T: ``full_margin``, or, for a pair already closer,
    ramping back from the current distance d_0 by what the less able of the two could gain
    alone moving away from the other (``recovery_ramps``): min(full, d_0 + max(ramp_k - 0.02,
    -0.0001)). Both facing away, that is v_max dt k, as with ``top-speed``; if either cannot gain
    ground, the pair holds d_0 (standing keeps it), and a pair that is asked to separate can
    do so with either robot alone (a robot facing one neighbour with another behind it is
    not asked to close in on the first to get away from the second). Standing is then
    feasible for every such pair on its own; g_h rows (``"homotopy"``) take the same margins
    along their own direction, which standing holds only while the references stay put."""
    out = []
    for i, j in pairs:
        e = x_init[i, :2] - x_init[j, :2]
        d0 = float(np.hypot(*e))
        if d0 >= full_margin:
            out.append(np.full(horizon, full_margin))
            continue
        e = e / d0 if d0 > 0 else np.array([1.0, 0.0])
        gain = np.minimum(ramp(x_init[i, 2], e), ramp(x_init[j, 2], -e))
        out.append(np.minimum(full_margin, _recovered(d0, gain)))
    return out


def _distance_callback(horizon: int):
    """||p^i_k - p^j_k||^2 for k = 1..T (eq. potential_BASE, g_b)."""
    T = horizon
    rows, cols = _pair_pattern(T)

    def value_and_jacobian(z):
        g, dgi, dgj = distance_constraint_values(z[:2 * T].reshape(T, 2), z[2 * T:].reshape(T, 2))
        return g, np.concatenate([dgi, dgj], axis=1).reshape(-1)

    return _numpy_constraint(value_and_jacobian, T, 4 * T, rows, cols), rows, cols


def homotopy_constraint_values(p_i: np.ndarray, p_j: np.ndarray, tau_i: np.ndarray,
                               beta_r, eps: float):
    """g_h^{ij}_k for arrays of positions (..., T, 2) (leading axes: pairs); returns
    (g, dg/dp_i, dg/dp_j).

    ``beta_r`` is the margin beta_o r_o, a scalar or one value per k (per pair and k).
    """
    beta_r = np.asarray(beta_r, dtype=float)
    d = p_j - tau_i
    n = np.sqrt(np.einsum("...j,...j->...", d, d))
    q = n + eps
    a = d / q[..., None]
    e = p_i - p_j
    g = np.einsum("...j,...j->...", a, e) + beta_r * np.einsum("...j,...j->...", a, a)
    # dA/dd = I/q - d d^T / (n q^2)  (symmetric); dg/dA = e + 2 beta_r A.
    w = e + 2.0 * (beta_r[..., None] if beta_r.ndim else beta_r) * a
    n_safe = np.maximum(n, 1e-12)
    dg_dd = w / q[..., None] - d * (np.einsum("...j,...j->...", d, w) / (n_safe * q * q))[..., None]
    return g, a, -a + dg_dd


def _homotopy_callback(horizon: int, tau_i: np.ndarray, margin: np.ndarray, eps: float,
                       mode: np.ndarray | None = None):
    """g_h^{ij}_k <= 0, k = 1..T; ``tau_i`` (T, 2), ``margin`` (T,) and ``mode`` (1,) are read
    at each call (the OCP updates them in place); with ``mode`` PAIR_DISTANCE the row is
    -||p_i - p_j||^2 (``pair_modes``; bounds -inf..-margin^2)."""
    T = horizon
    rows, cols = _pair_pattern(T)

    def value_and_jacobian(z):
        p_i, p_j = z[:2 * T].reshape(T, 2), z[2 * T:].reshape(T, 2)
        if mode is not None and mode[0] == PAIR_DISTANCE:
            g, dgi, dgj = (-v for v in distance_constraint_values(p_i, p_j))
        else:
            g, dgi, dgj = homotopy_constraint_values(p_i, p_j, tau_i, margin, eps)
        return g, np.concatenate([dgi, dgj], axis=1).reshape(-1)

    return _numpy_constraint(value_and_jacobian, T, 4 * T, rows, cols), rows, cols


def _obstacle_pattern(horizon: int):
    """Sparsity of a per-k constraint of one agent against data, over z = [p_1..p_T]."""
    k = np.repeat(np.arange(horizon), 2)
    return k, 2 * k + np.tile([0, 1], horizon)


def _obstacle_callback(horizon: int, kind: str, obstacle: np.ndarray, tau_i: np.ndarray,
                       margin: np.ndarray, eps: float):
    """Agent i against a predicted agent's positions ``obstacle`` (T, 2), data read at each
    call (updated in place): ``"distance"`` ||p_k - o_k||^2, or ``"homotopy"`` g_h^{io}_k
    (i's references ``tau_i``, margin ``margin``)."""
    T = horizon
    rows, cols = _obstacle_pattern(T)

    def value_and_jacobian(z):
        p = z.reshape(T, 2)
        if kind == "distance":
            g, dgi, _ = distance_constraint_values(p, obstacle)
        else:
            g, dgi, _ = homotopy_constraint_values(p, obstacle, tau_i, margin, eps)
        return g, dgi.reshape(-1)

    return _numpy_constraint(value_and_jacobian, T, 2 * T, rows, cols), rows, cols


def obstacle_intrusion(states: np.ndarray, obstacles, margins) -> float:
    """How far [m] the planned positions (N, T+1, 3) come inside ``margins`` (N, O, T) of the
    predicted agents' positions (O, T+1, 2) at k = 1..T (0: nowhere)."""
    if obstacles is None or not len(obstacles):
        return 0.0
    d = np.linalg.norm(states[:, None, 1:, :2] - np.asarray(obstacles)[None, :, 1:], axis=-1)
    return float(np.max(margins - d, initial=0.0))


def obstacle_margins(x_init: np.ndarray, obstacles: np.ndarray, margin: np.ndarray,
                     ramp: np.ndarray) -> np.ndarray:
    """(N, O, T) distance each agent keeps from each predicted agent at k = 1..T: ``margin``
    (T,), or where that cannot be had, no less than the agent standing still would keep from
    it at step k, plus ``ramp`` (what moving away at top speed gains): a predicted agent that
    walks at a robot does not make its OCP infeasible (the robot gets out of the way as well
    as it can) and one already closer than the margin is let go of gradually. (Not
    ``separation_gain``: a robot can also gain on a walker by moving across its way, which
    that leaves out, and would let the plans pass closer to walkers.)"""
    d_stay = np.linalg.norm(x_init[:, None, None, :2] - obstacles[None, :, 1:], axis=-1)  # (N, O, T)
    return np.minimum(margin[None, None, :], np.maximum(d_stay - RECOVERY_SLACK, 0.0) + ramp)


def agent_cost(states: np.ndarray, commands: np.ndarray, references: np.ndarray,
               weights: WeightsConfig) -> float:
    """J^i of eq. individual_ocp: tracking of tau_0..tau_T, control effort, terminal cost."""
    e = states[:, :2] - references
    w = np.array([weights.w_x, weights.w_y])
    tracking = float(np.sum(w * e[:-1] ** 2)) + weights.w_terminal * float(np.sum(e[-1] ** 2))
    effort = float(np.sum(np.array([weights.w_v, weights.w_omega]) * commands ** 2))
    return tracking + effort


def potential(states: np.ndarray, commands: np.ndarray, references: np.ndarray,
              weights: WeightsConfig, switching_penalty: float = 0.0) -> float:
    """Phi = sum_i J^i + lambda (eq. potential_nom); arrays (N, T+1, 3), (N, T, 2), (N, T+1, 2)."""
    return sum(agent_cost(states[i], commands[i], references[i], weights)
               for i in range(len(states))) + switching_penalty


def guess_from_references(x_init: np.ndarray, references: np.ndarray, dt: float,
                          limits: LimitsConfig) -> tuple[np.ndarray, np.ndarray]:
    """Initial guess (X, U) that drives along the references (no cold zeros): at each step,
    turn toward the next reference point and move as far as the bounds allow.

    Shapes (..., 3) and (..., T+1, 2) -> (..., T+1, 3), (..., T, 2): all agents at once.
    """
    references = np.asarray(references, dtype=float)
    T = references.shape[-2] - 1
    lead = references.shape[:-2]
    X = np.empty(lead + (T + 1, 3))
    U = np.zeros(lead + (T, 2))
    X[..., 0, :] = x_init
    for k in range(T):
        delta = references[..., k + 1, :] - X[..., k, :2]
        dist = np.hypot(delta[..., 0], delta[..., 1])
        err = wrap_angle(np.arctan2(delta[..., 1], delta[..., 0]) - X[..., k, 2])
        moving = dist > 1e-6
        # np.minimum(np.maximum()): np.clip without its Python wrapper (80 calls a guess)
        U[..., k, 1] = np.where(moving, np.minimum(np.maximum(err / dt, limits.omega_min), limits.omega_max), 0.0)
        U[..., k, 0] = np.where(moving, np.minimum(np.maximum(dist / dt * np.maximum(np.cos(err), 0.0),
                                                              limits.v_min), limits.v_max), 0.0)
        X[..., k + 1, :] = unicycle_step(X[..., k, :], U[..., k, :], dt)
    return X, U


class PotentialGameOcp:
    """The potential-game OCP for N agents, built once and re-solved each tick.

    ``coupling`` is ``"distance"`` (baseline g_b) or ``"homotopy"`` (g_h, references needed
    for every ordered pair). Call :meth:`solve` with the initial joint state, the references
    tau (N, T+1, 2) and an initial guess.
    """

    def __init__(self, num_agents: int, control: ControlConfig, limits: LimitsConfig,
                 weights: WeightsConfig, game: GameConfig, coupling: str = "distance",
                 beta_r: float = 1.0, epsilon: float = 1e-6, obstacles: int = 0,
                 obstacle_margin: np.ndarray | None = None):
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling: unknown {coupling!r} (choose from {COUPLINGS})")
        self.num_agents = N = num_agents
        self.horizon = T = control.horizon
        self.dt = control.dt
        self.weights = weights
        self.limits = limits
        self.coupling = coupling
        prog = self.prog = MathematicalProgram()
        self.X = [prog.NewContinuousVariables(T + 1, 3, f"x{i}") for i in range(N)]
        self.U = [prog.NewContinuousVariables(T, 2, f"u{i}") for i in range(N)]
        # Homotopy references of each agent at k = 1..T, updated in place each tick.
        self._tau = np.zeros((N, T, 2))

        self._init_bounds = []
        self._u_bounds = []  # per agent, its controls' box; u_0's entries are set per solve
        self._first_control = None  # the u_0 box in force (``_set_first_control``)
        self._tracking = []
        for i in range(N):
            self._init_bounds.append(prog.AddBoundingBoxConstraint(
                np.zeros(3), np.zeros(3), self.X[i][0, :]))
            self._u_bounds.append(prog.AddBoundingBoxConstraint(
                *(np.tile(b, T) for b in limits.bounds()), self.U[i].reshape(-1)))
            positions = self.X[i][:, :2].reshape(-1)
            self._tracking.append(prog.AddQuadraticCost(
                np.eye(2 * (T + 1)), np.zeros(2 * (T + 1)), 0.0, positions, is_convex=True))
            effort = np.tile([2.0 * weights.w_v, 2.0 * weights.w_omega], T)
            prog.AddQuadraticCost(np.diag(effort), np.zeros(2 * T), 0.0,
                                  self.U[i].reshape(-1), is_convex=True)
            fn, rows, cols = _dynamics_callback(T, self.dt)
            z = np.concatenate([self.X[i].reshape(-1), self.U[i].reshape(-1)])
            b = prog.AddConstraint(fn, np.zeros(3 * T), np.zeros(3 * T), z, f"dynamics_{i}")
            b.evaluator().SetGradientSparsityPattern(list(zip(rows.tolist(), cols.tolist())))

        self.pairs = []
        self._pair_bindings = []
        self._full_margin = game.min_distance if coupling == "distance" else beta_r
        self._margins = []  # per pair, (T,) margin at k = 1..T, updated in place
        self._modes = []    # per pair, (1,) its ``pair_modes`` entry, updated in place
        for i in range(N):
            for j in range(N):
                if i == j or (coupling == "distance" and j < i):
                    continue
                z = np.concatenate([self.X[i][1:, :2].reshape(-1), self.X[j][1:, :2].reshape(-1)])
                if coupling == "distance":
                    fn, rows, cols = _distance_callback(T)
                    lb, ub = np.full(T, game.min_distance ** 2), np.full(T, np.inf)
                else:
                    margin = np.full(T, float(beta_r))
                    self._margins.append(margin)
                    self._modes.append(np.full(1, PAIR_HOMOTOPY))
                    fn, rows, cols = _homotopy_callback(T, self._tau[i], margin, epsilon, self._modes[-1])
                    lb, ub = np.full(T, -np.inf), np.zeros(T)
                b = prog.AddConstraint(fn, lb, ub, z, f"{coupling}_{i}_{j}")
                b.evaluator().SetGradientSparsityPattern(list(zip(rows.tolist(), cols.tolist())))
                self.pairs.append((i, j))
                self._pair_bindings.append(b)
        self._ramp = limits.v_max * self.dt * np.arange(1, T + 1)  # predicted agents' (obstacle_margins)
        self._pair_ramp = recovery_ramps(game.recovery_ramp, limits, self.dt, T)

        # Predicted agents (not players): their positions at k = 1..T are data, updated in
        # place each solve; every agent keeps the distance margin from them (growing along
        # the horizon), and with g_h also its homotopy constraint against them. Hard here
        # (slack variables made SNOPT several times slower), feasible by their margins
        # (``obstacle_margins``: no less than standing still keeps); soft in SQP-RTI.
        self.num_obstacles = O = obstacles
        self._obstacles = np.zeros((O, T, 2))
        self._obstacle_margin = (np.full(T, game.min_distance) if obstacle_margin is None
                                 else np.asarray(obstacle_margin, float))
        self._obstacle_h_margin = np.full((N, O, T), float(beta_r))
        self._obstacle_bindings = []  # (i, o, kind, binding)
        kinds = ("distance", "homotopy") if coupling == "homotopy" else ("distance",)
        for i in range(N):
            for o in range(O):
                for kind in kinds:
                    fn, rows, cols = _obstacle_callback(T, kind, self._obstacles[o], self._tau[i],
                                                        self._obstacle_h_margin[i, o], epsilon)
                    lb, ub = ((self._obstacle_margin ** 2, np.full(T, np.inf)) if kind == "distance"
                              else (np.full(T, -np.inf), np.zeros(T)))
                    b = prog.AddConstraint(fn, lb, ub, self.X[i][1:, :2].reshape(-1), f"{kind}_{i}_obstacle{o}")
                    b.evaluator().SetGradientSparsityPattern(list(zip(rows.tolist(), cols.tolist())))
                    self._obstacle_bindings.append((i, o, kind, b))

        # Index of every variable in the program's decision vector, for fast warm starts.
        self._x_index = np.array([prog.FindDecisionVariableIndices(self.X[i].reshape(-1))
                                  for i in range(N)]).reshape(N, T + 1, 3)
        self._u_index = np.array([prog.FindDecisionVariableIndices(self.U[i].reshape(-1))
                                  for i in range(N)]).reshape(N, T, 2)

        self.solver_name = game.solver
        self.options = SolverOptions()
        if game.solver == "snopt":
            self.solver = SnoptSolver()
            sid = self.solver.solver_id()
            self.options.SetOption(sid, "Major optimality tolerance", game.major_optimality_tolerance)
            self.options.SetOption(sid, "Major feasibility tolerance", game.major_feasibility_tolerance)
            self.options.SetOption(sid, "Major iterations limit", game.major_iterations_limit)
            self.options.SetOption(sid, "Iterations limit", game.iterations_limit)
        else:
            self.solver = IpoptSolver()
            sid = self.solver.solver_id()
            self.options.SetOption(sid, "max_iter", game.ipopt_max_iter)
            self.options.SetOption(sid, "tol", game.ipopt_tol)
            self.options.SetOption(sid, "print_level", 0)
        if not self.solver.available():
            raise RuntimeError(f"game.solver: {game.solver!r} is not available in this pydrake build")

    def _set_obstacles(self, x_init: np.ndarray, obstacles) -> None:
        """The predicted agents' positions (O, T+1, 2) and the margins kept from them."""
        if not self.num_obstacles:
            return
        obstacles = np.asarray(obstacles, float)
        self._obstacles[:] = obstacles[:, 1:]
        margins = self._current_obstacle_margins = obstacle_margins(x_init, obstacles, self._obstacle_margin, self._ramp)
        self._obstacle_h_margin[:] = np.minimum(self._full_margin, margins) if self.coupling == "homotopy" else 0.0
        for i, o, kind, b in self._obstacle_bindings:
            if kind == "distance":
                b.evaluator().set_bounds(margins[i, o] ** 2, np.full(self.horizon, np.inf))

    def _set_references(self, x_init: np.ndarray, references: np.ndarray) -> None:
        T, w = self.horizon, self.weights
        wk = np.tile([w.w_x, w.w_y], (T + 1, 1))
        wk[-1] = w.w_terminal
        for i in range(self.num_agents):
            self._init_bounds[i].evaluator().set_bounds(x_init[i], x_init[i])
            r = references[i]
            diag = (2.0 * wk).reshape(-1)
            self._tracking[i].evaluator().UpdateCoefficients(
                np.diag(diag), (-2.0 * wk * r).reshape(-1), float(np.sum(wk * r * r)), True)
        self._tau[:] = references[:, 1:, :]
        margins = coupling_margins(x_init, self.pairs, self._full_margin, self._pair_ramp, T)
        for n, margin in enumerate(margins):
            if self.coupling == "distance":
                self._pair_bindings[n].evaluator().set_bounds(margin ** 2, np.full(T, np.inf))
            else:
                self._margins[n][:] = margin
                if self._modes[n][0] == PAIR_DISTANCE:
                    self._pair_bindings[n].evaluator().set_bounds(np.full(T, -np.inf), -margin ** 2)

    def _set_absent(self, absent) -> None:
        """Local classes: the pairs' rows by ``pair_modes`` (``absent`` = (players (N, N),
        predicted agents (N, O)) bool, or None: every pair present), and no g_h row against
        a predicted agent outside a player's neighbourhood (its distance row stays)."""
        if self.coupling != "homotopy":
            return
        pairs, obstacles = (None, None) if absent is None else absent
        T = self.horizon
        for n, mode in enumerate(pair_modes(self.pairs, pairs)):
            if self._modes[n][0] != mode:
                self._modes[n][0] = mode
                ub = np.zeros(T) if mode == PAIR_HOMOTOPY else np.full(T, np.inf)
                self._pair_bindings[n].evaluator().set_bounds(np.full(T, -np.inf), ub)
        for i, o, kind, b in self._obstacle_bindings:
            if kind == "homotopy":
                out = obstacles is not None and bool(obstacles[i][o])
                b.evaluator().set_bounds(np.full(T, -np.inf), np.full(T, np.inf if out else 0.0))

    def _set_first_control(self, first_control) -> None:
        """u_0's bounds: the limits, or within them the box ``first_control`` = (lower, upper),
        each (N, 2) (``mpc.first_control_box``: what the safety filter's rate limits pass)."""
        if first_control is None and self._first_control is None:
            return
        limits = [np.tile(bound, self.horizon) for bound in self.limits.bounds()]
        for i, b in enumerate(self._u_bounds):
            lower, upper = (bound.copy() for bound in limits)
            if first_control is not None:
                lower[:2], upper[:2] = first_control[0][i], first_control[1][i]
            b.evaluator().set_bounds(lower, upper)
        self._first_control = first_control

    def solve(self, x_init: np.ndarray, references: np.ndarray,
              initial_states: np.ndarray, initial_commands: np.ndarray,
              obstacles: np.ndarray | None = None, patient: bool = False,
              absent=None, first_control=None) -> OcpSolution:
        """Solve from joint state x_init (N, 3) tracking references (N, T+1, 2), away from the
        predicted agents' positions ``obstacles`` (O, T+1, 2) (``patient``: SQP-RTI's; SNOPT
        always converges or fails; ``absent``: ``_set_absent``; ``first_control``:
        ``_set_first_control``)."""
        self._set_absent(absent)
        self._set_first_control(first_control)
        self._set_references(np.asarray(x_init, float), np.asarray(references, float))
        self._set_obstacles(np.asarray(x_init, float), obstacles)
        guess = np.zeros(self.prog.num_vars())
        guess[self._x_index] = initial_states
        guess[self._u_index] = initial_commands
        start = time.perf_counter()
        try:
            result = self.solver.Solve(self.prog, guess, self.options)
        except Exception:  # a solver error is a failed solve, never a crash
            elapsed = time.perf_counter() - start
            return OcpSolution(False, int(SolutionResult.kSolverSpecificError), np.inf,
                               np.asarray(initial_states), np.asarray(initial_commands),
                               elapsed, self.solver_name)
        elapsed = time.perf_counter() - start
        z = result.GetSolution()
        states, commands = z[self._x_index], z[self._u_index]
        ok = bool(result.is_success()) and bool(np.all(np.isfinite(z)))
        cost = float(result.get_optimal_cost()) if ok else np.inf
        intrusion = (obstacle_intrusion(states, obstacles, self._current_obstacle_margins)
                     if self.num_obstacles else 0.0)
        return OcpSolution(ok, int(result.get_solution_result()), float(cost), states, commands,
                           elapsed, self.solver_name, intrusion)

    def guess_from_references(self, x_init: np.ndarray, references: np.ndarray):
        """Joint initial guess from the references (see :func:`guess_from_references`)."""
        return guess_from_references(x_init, references, self.dt, self.limits)
