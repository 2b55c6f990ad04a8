"""SQP-RTI solver mode (``game: {solver: sqp-rti}``): one QP per tick and candidate.

Around a linearization point (the shifted previous solution, or the references for a new
class) the potential-game OCP becomes a QP: the quadratic cost as is, the unicycle dynamics
(``dynamics.unicycle_step_with_jacobians``) and the coupling constraints (``ocp``'s distance or
homotopy constraint, same functions) linearized, each coupling row with an L1-penalized slack
so that no linearization is ever infeasible. After the step the nonlinear coupling
violation is checked: a step that leaves the true constraints violated by more than
``game.rti_violation_tolerance`` counts as a failed solve. Up to ``game.rti_iterations`` steps
a tick (with ``rti_early_exit``: stop once the check passes, and give up once a step shrinks
the violation by less than ``rti_min_contraction`` or leaves it above
``rti_give_up_violation`` metres).

The check is on the QP's states, which satisfy the dynamics as linearized: the plan's controls
rolled out land elsewhere by the linearization error (second order in the step; at the
applied u_0, one step from the measured state, negligible). Checking the rollout instead
(with a line search on the controls) was tried: Table I 99/100 with 640 failure ticks
against 100/100 with 250. Where the difference matters, a failed tick replaying an old
plan open loop, ``mpc.fallback_tick`` rolls the plan out and brakes instead when it would
bring robots together.

Rows against predicted agents (walkers; ``obstacle_values``) are soft: their slacks are
penalized like the others', but the check after a step is on the players' rows only (a walker
can make its rows infeasible; the plan then keeps as far from it as the QP can), and the
solution reports how far it intrudes (``OcpSolution.intrusion``).

Constraint screening: a coupling row already satisfied by more than
``game.rti_screen_distance`` metres at the linearization point is left out of the QP (at
N = 6 half the hyperplane rows are inactive by more than 1 m); the nonlinear check after the
step still covers every row, so a row left out that the step violates fails the check and is
in the next step's QP. PIQP's problem holds only the kept rows and their slacks (a slack of
a row left out would sit at 0 as one more bounded variable: dropping them cut PIQP's solve
by ~15 % at N = 6, same solution), and it is set up for every QP (~1 ms at N = 6, against
~8 ms for its solve; the row set changes at 99 % of the QPs at N = 12, and a solver updated
in place answers 1e-11 apart from a new one, so the plans would depend on which process
solved what before); OSQP keeps every row (its setup is fixed).

Rows by stride (``game.rti_row_stride`` = s): a players' coupling row more than
STRIDE_DENSE_DISTANCE clear of its bound at the linearization point, and at least s stages
from a row of its pair that is not, enters the QP only at stages k = 1, 1 + s, 1 + 2s, ...
and T; the check after the step is on every stage. Two points in straight relative motion
that keep distance r at two stages come no closer than sqrt(r^2 - (d/2)^2) between them, d
their relative motion over the s steps (at most 2 v_max s dt, 0.33 m at s = 3): 1.4 cm under
r = 1 m, against the 0.2 m those rows have to spare. Thinned near their bound, rows put back
as they get violated chase each other from stage to stage (converged 5 cm inside); without
the s stages round them, a step's violation moves to the next stage left out: at N = 12
7 times the failed solves. The rows against predicted agents keep every stage (walkers move
faster). At N = 12 a QP then holds half the rows (700 of 1400), and the game's time a tick
halves (README, Table II).

A coarser tail (``game.rti_fine_stages`` = f, ``rti_tail_step`` = m; ``qp_stage_times``):
the QP has a stage on every step k <= f, then every m-th, each tail control held over its m
steps and standing for their tracking terms (their weights and references lumped onto it).
The plan is returned on every step (``_on_every_step``: the exact zero-order-hold step from
the QP stage before, so the states are the controls' rollout), and the check after a step
is on every step. Between two tail stages robots lose at most r - sqrt(r^2 - (d/2)^2), d <=
2 v_max m dt (0.6 cm at m = 2); the stride counts QP stages, so a clear row is in the tail's
QP every 6 steps (d <= 0.66 m: 5.6 cm of the 0.2 m it has to spare). At N = 12 the QP has
25 stages instead of 40, and a QP takes half the time (README, Table II).

QP solvers (``game.rti_qp_solver``), picked by measurement on the QPs of the homotopy game
(``homogame benchmark timing``): ``piqp`` (default), a sparse proximal interior-point method
given the equalities, the coupling rows and the variable bounds separately; about 20
iterations whatever the conditioning, 20-25 ms per QP at N = 6 with every row, 12-14 ms
screened. Its duality-gap tolerance is set to ``rti_qp_tolerance`` too (its default 1e-8
cost ~4 more iterations for nothing the check after the step sees) and its Ruiz scaling is
off (the data is in metres and seconds: scaling cost ~8 % and saved no iteration). ``osqp`` (ADMM), warm-started
in the primal (the linearization point) and the dual (the previous solve): fast on the
distance-coupled baseline (DESIGN.md section 7: 2.1 / 5.5 ms at N = 3 / 6), but on the
homotopy game's slack-penalized hyperplane rows it needs 800-1900 iterations (18 ms at N = 3,
120-170 ms at N = 6).
"""

from __future__ import annotations

import time

import numpy as np
import osqp
from scipy import sparse

from ..config import ControlConfig, GameConfig, LimitsConfig, WeightsConfig
from ..dynamics import unicycle_step, unicycle_step_with_jacobians
from .ocp import (COUPLINGS, PAIR_DISTANCE, PAIR_DROPPED, OcpSolution, coupling_margins,
                  distance_constraint_values, pair_modes,
                  guess_from_references, homotopy_constraint_values, obstacle_intrusion,
                  obstacle_margins, potential, recovery_ramps)

STATUS_SOLVED = ("solved", "solved inaccurate")
DROPPED_ROW = 1e6  # a pair's row without g_h (local classes): satisfied by this much, screened out
STRIDE_DENSE_DISTANCE = 0.2  # [m] a row off the stride this near its bound is in the QP
PATIENT_STEPS = 3  # a patient solve (the retry before a fallback) takes this many times the steps
PATIENT_WINDOW = 3  # ... and gives up once this many steps in a row bring the violation no lower
PATIENT_PROGRESS = 0.9  # than this times the lowest before them (``SqpRtiOcp.solve``)


def qp_stage_times(horizon: int, fine_stages: int, tail_step: int) -> np.ndarray:
    """The steps k_0 = 0 < ... < k_T = horizon at which the QP has stages: every step up to
    ``fine_stages``, then every ``tail_step``-th (``game.rti_fine_stages``, ``rti_tail_step``),
    and the horizon's end. tail_step 1: every step (the OCP of eq. potential_nom as posed)."""
    fine = min(max(fine_stages, 0), horizon) if tail_step > 1 else horizon
    ks = list(range(fine + 1)) + list(range(fine + tail_step, horizon + 1, tail_step))
    if ks[-1] != horizon:
        ks.append(horizon)
    return np.array(ks, int)


class SqpRtiOcp:
    """Same interface as ``PotentialGameOcp``: ``solve(x_init, references, X0, U0)``."""

    def __init__(self, num_agents: int, control: ControlConfig, limits: LimitsConfig,
                 weights: WeightsConfig, game: GameConfig, coupling: str = "distance",
                 beta_r: float = 1.0, epsilon: float = 1e-6, obstacles: int = 0,
                 obstacle_margin: np.ndarray | None = None):
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling: unknown {coupling!r} (choose from {COUPLINGS})")
        N = self.num_agents = num_agents
        self.horizon = control.horizon
        self.dt = control.dt
        # the QP's stages (``qp_stage_times``): k_0 = 0 < k_1 < ... < k_T = horizon
        self._ks = qp_stage_times(control.horizon, game.rti_fine_stages, game.rti_tail_step)
        T = self._stages = len(self._ks) - 1  # from here on, T counts the QP's stages
        self._dt_q = control.dt * np.diff(self._ks)  # each QP step's length
        self._kq = self._ks[1:] - 1  # the column of QP stage j >= 1 in (..., horizon) arrays
        # step k holds QP stage _interval[k]'s control; _lump[j, k]: stage k lumps into QP stage j
        self._interval = np.searchsorted(self._ks, np.arange(self.horizon), side="right") - 1
        self._lump = (np.searchsorted(self._ks, np.arange(self.horizon + 1))[None, :]
                      == np.arange(T + 1)[:, None]).astype(float)  # (T+1, horizon+1)
        # the steps between QP stages, the QP stage each one follows and how long after it
        self._between = np.setdiff1d(np.arange(self.horizon + 1), self._ks)
        self._between_from = self._interval[self._between]
        self._between_dt = (self._between - self._ks[self._between_from]) * control.dt
        self.weights, self.limits, self.coupling = weights, limits, coupling
        self.game = game
        self.beta_r, self.epsilon = beta_r, epsilon
        self.solver_name = "sqp-rti"
        self.pairs = [(i, j) for i in range(N) for j in range(N)
                      if i != j and (coupling == "homotopy" or i < j)]
        P_ = len(self.pairs)
        self._pair_i = np.array([i for i, _ in self.pairs], int)
        self._pair_j = np.array([j for _, j in self.pairs], int)
        # rows against predicted agents (data): (agent, obstacle, kind) groups of T rows
        self.num_obstacles = obstacles
        kinds = ("distance", "homotopy") if coupling == "homotopy" else ("distance",)
        self.obstacle_rows = [(i, o, kind) for i in range(N) for o in range(obstacles) for kind in kinds]
        Q_ = len(self.obstacle_rows)
        self._obs_i = np.array([i for i, _, _ in self.obstacle_rows], int)
        self._obs_o = np.array([o for _, o, _ in self.obstacle_rows], int)
        self._obs_distance = np.array([k == "distance" for _, _, k in self.obstacle_rows], bool)
        self._absent = self._modes = None  # this solve's local classes (``solve``'s ``absent``)
        self._obstacle_margin = (np.full(self.horizon, game.min_distance) if obstacle_margin is None
                                 else np.asarray(obstacle_margin, float))
        nxu = 3 * (T + 1) + 2 * T
        self.nx = N * nxu
        self.nz = self.nx + (P_ + Q_) * T
        self._x_base = [i * nxu for i in range(N)]
        self._u_base = [i * nxu + 3 * (T + 1) for i in range(N)]

        # Cost: 0.5 z'Pz + q'z. Positions tracked (terminal weight at k = T), effort on u,
        # an L1 penalty on the slacks; a tiny diagonal keeps P positive definite.
        # A QP stage of the tail stands for the fine stages it lumps (their weights and
        # references summed onto it) and holds its control over its fine steps.
        diag = np.full(self.nz, 1e-8)
        wk = np.tile([weights.w_x, weights.w_y], (self.horizon + 1, 1))
        wk[-1] = weights.w_terminal
        self._wk = wk  # per fine stage
        wq = self._lump @ wk
        held = self._dt_q / control.dt  # fine steps each QP control is held for
        for i in range(N):
            X = self._x_base[i] + np.arange(3 * (T + 1)).reshape(T + 1, 3)
            diag[X[:, :2].reshape(-1)] += 2.0 * wq.reshape(-1)
            U = self._u_base[i] + np.arange(2 * T).reshape(T, 2)
            diag[U[:, 0]] += 2.0 * weights.w_v * held
            diag[U[:, 1]] += 2.0 * weights.w_omega * held
        self._P = sparse.diags(diag).tocsc()
        self._position_index = np.stack([self._x_base[i] + np.arange(3 * (T + 1)).reshape(T + 1, 3)[:, :2]
                                         for i in range(N)])  # z index of p^i_k, (N, T+1, 2)
        self._q = np.zeros(self.nz)
        self._q[self.nx:] = game.rti_slack_penalty

        rows, cols = [], []
        r = 0
        self._rows = {}
        # x_i0 = x_init
        self._rows["init"] = r
        for i in range(N):
            for c in range(3):
                rows.append(r); cols.append(self._x_base[i] + c); r += 1
        # dynamics: x_{k+1} - A x_k - B u_k = f(xb, ub) - A xb - B ub
        self._rows["dyn"] = r
        self._dyn_entries = len(rows)
        for i in range(N):
            for k in range(T):
                for a in range(3):
                    rows.append(r); cols.append(self._x_base[i] + 3 * (k + 1) + a)
                    for b in range(3):
                        rows.append(r); cols.append(self._x_base[i] + 3 * k + b)
                    for b in range(2):
                        rows.append(r); cols.append(self._u_base[i] + 2 * k + b)
                    r += 1
        self._dyn_end = len(rows)
        # control bounds
        self._rows["u"] = r
        for i in range(N):
            for k in range(2 * T):
                rows.append(r); cols.append(self._u_base[i] + k); r += 1
        # coupling, k = 1..T, with slack
        self._rows["pair"] = r
        self._pair_start = len(rows)
        for n, (i, j) in enumerate(self.pairs):
            for k in range(1, T + 1):
                for who in (i, j):
                    for c in range(2):
                        rows.append(r); cols.append(self._x_base[who] + 3 * k + c)
                rows.append(r); cols.append(self.nx + n * T + (k - 1))
                r += 1
        self._pair_end = len(rows)
        # against predicted agents, k = 1..T, with slack: entries p_i, slack
        for n, (i, _, _) in enumerate(self.obstacle_rows):
            for k in range(1, T + 1):
                for c in range(2):
                    rows.append(r); cols.append(self._x_base[i] + 3 * k + c)
                rows.append(r); cols.append(self.nx + (P_ + n) * T + (k - 1))
                r += 1
        self._obs_end = len(rows)
        # slack >= 0
        self._rows["slack"] = r
        for s in range((P_ + Q_) * T):
            rows.append(r); cols.append(self.nx + s); r += 1
        self.m = r
        self._coo_rows, self._coo_cols = np.array(rows), np.array(cols)
        self._vals = np.ones(len(rows))
        # CSC data order <- COO entry order (entries are unique).
        order = sparse.csc_matrix((np.arange(1, len(rows) + 1, dtype=float), (rows, cols)),
                                  shape=(self.m, self.nz))
        self._csc_from_coo = (order.data - 1).astype(int)
        self._A = sparse.csc_matrix((self._vals, (rows, cols)), shape=(self.m, self.nz))
        self._l = np.zeros(self.m)
        self._u = np.zeros(self.m)
        ru, rp, rs = self._rows["u"], self._rows["pair"], self._rows["slack"]
        self._l[ru:rp], self._u[ru:rp] = (np.tile(b, N * T) for b in limits.bounds())
        self._l[rs:] = 0.0
        self._u[rs:] = np.inf
        # Coupling signs: distance rows are "J p + s >= rhs", homotopy rows "J p - s <= rhs".
        self._slack_sign = 1.0 if coupling == "distance" else -1.0
        self._ramp = limits.v_max * self.dt * np.arange(1, self.horizon + 1)  # predicted agents' (ocp.obstacle_margins)
        self._pair_ramp = recovery_ramps(game.recovery_ramp, limits, self.dt, self.horizon)
        self._row_stride = game.rti_row_stride
        k = np.arange(1, T + 1)  # the players' rows of stages off the stride (``rti_row_stride``)
        off = ((k - 1) % self._row_stride != 0) & (k != T)
        self._off_stride = off[None, :] if off.any() else None
        self._full_margin = game.min_distance if coupling == "distance" else beta_r
        self.qp_solver = game.rti_qp_solver
        if self.qp_solver == "osqp":
            self._solver = osqp.OSQP()
            self._solver.setup(self._P, self._q, self._A, self._l, self._u, verbose=False,
                               eps_abs=game.rti_qp_tolerance, eps_rel=game.rti_qp_tolerance,
                               max_iter=game.rti_qp_max_iter, polishing=False, warm_starting=True)
        else:
            self._setup_piqp(np.array(rows), np.array(cols))
        self._u0_rows = ru + 2 * T * np.arange(N)[:, None] + np.arange(2)       # (N, 2) rows of u_0
        self._u0_cols = np.array(self._u_base)[:, None] + np.arange(2)           # (N, 2) its z index
        self._limits_box = tuple(np.tile(b, (N, 1)) for b in limits.bounds())  # u_0 without a box
        self._u0_box = self._limits_box
        self._y = None
        self.last_slack = np.zeros(self.nz - self.nx)
        self.last_steps, self.last_violation = 0, np.inf

    def _setup_piqp(self, rows: np.ndarray, cols: np.ndarray) -> None:
        """PIQP's form: A z = b (initial state, dynamics), h_l <= G z <= h_u (coupling rows),
        x_l <= z <= x_u (controls; slacks >= 0), from the same COO entries as ``_A``. The
        solver itself is set up per screened row set (``_piqp_for``)."""
        import piqp

        ru, rp, rs = self._rows["u"], self._rows["pair"], self._rows["slack"]

        def block(mask, offset, m, fmt):
            order = fmt((np.arange(1, mask.sum() + 1, dtype=float),
                         (rows[mask] - offset, cols[mask])), shape=(m, self.nz))
            entries = np.flatnonzero(mask)[(order.data - 1).astype(int)]
            mat = fmt((self._vals[entries], order.indices, order.indptr), shape=(m, self.nz))
            return mat, entries

        self._eq, self._eq_entries = block(rows < ru, 0, ru, sparse.csc_matrix)
        # CSR: the screened row sets are row slices
        self._G, self._G_entries = block((rows >= rp) & (rows < rs), rp, rs - rp, sparse.csr_matrix)
        x_l, x_u = np.full(self.nz, -np.inf), np.full(self.nz, np.inf)
        T = self._stages
        for i in range(self.num_agents):
            U = self._u_base[i] + np.arange(2 * T)
            x_l[U], x_u[U] = self._l[ru + 2 * T * i:ru + 2 * T * (i + 1)], \
                self._u[ru + 2 * T * i:ru + 2 * T * (i + 1)]
        x_l[self.nx:] = 0.0
        self._x_bounds = (x_l, x_u)
        self._P_diag = self._P.diagonal()
        self._piqp = piqp
        self._piqp_solved = piqp.PIQP_SOLVED

    def _piqp_for(self, keep: np.ndarray, q: np.ndarray):
        """A PIQP solver set up for the kept coupling rows (see the module docstring). Its
        variables are z's states and controls, then the slacks of the kept rows only."""
        ru, rp, rs = self._rows["u"], self._rows["pair"], self._rows["slack"]
        l, u, nx = self._l, self._u, self.nx
        kept = np.flatnonzero(keep)
        nv = nx + kept.size
        self._eq.data[:] = self._vals[self._eq_entries]
        eq = self._eq  # no slack columns: the same CSC data, nv columns
        eq = sparse.csc_matrix((eq.data, eq.indices, np.concatenate(
            [eq.indptr[:nx + 1], np.full(kept.size, eq.indptr[nx])])), shape=(ru, nv))
        self._G.data[:] = self._vals[self._G_entries]
        G = self._G[kept]  # the slack of row r is column nx + r: renumber to nx + its rank
        slack_cols = G.indices >= nx
        G.indices[slack_cols] = nx + np.searchsorted(kept, G.indices[slack_cols] - nx)
        G = sparse.csr_matrix((G.data, G.indices, G.indptr), shape=(kept.size, nv)).tocsc()
        h_l, h_u = l[rp:rs][keep], u[rp:rs][keep]
        c = np.concatenate([q[:nx], q[nx + kept]])
        self._piqp_vars = np.concatenate([np.arange(nx), nx + kept])  # z index of each variable
        x_l, x_u = self._x_bounds
        v = self._piqp_vars
        solver = self._piqp.SparseSolver()
        st = solver.settings
        st.verbose = False
        st.eps_abs = st.eps_rel = self.game.rti_qp_tolerance
        st.eps_duality_gap_abs = st.eps_duality_gap_rel = self.game.rti_qp_tolerance
        st.max_iter = self.game.rti_qp_max_iter
        st.kkt_solver = self._piqp.KKTSolver.sparse_ldlt_eq_cond
        st.preconditioner_iter = 0  # see the module docstring
        d = self._P_diag[v]  # P's diagonal, its zeros left out (as sparse.diags(d).tocsc() would)
        on = np.flatnonzero(d)
        P = sparse.csc_matrix((d[on], on, np.concatenate([[0], np.cumsum(d != 0)])), shape=(v.size, v.size))
        solver.setup(P, c, eq, l[:ru], G, h_l, h_u, x_l[v], x_u[v])
        return solver

    def _solve_qp(self, q: np.ndarray, z0: np.ndarray, keep: np.ndarray):
        """Solve the QP with the current values and the coupling rows ``keep`` (PIQP; OSQP
        keeps every row); returns (status, z) — z None unless solved."""
        l, u, vals = self._l, self._u, self._vals
        if self.qp_solver == "osqp":
            self._solver.update(q=q, l=l, u=u, Ax=vals[self._csc_from_coo])
            if self._y is not None:
                self._solver.warm_start(x=z0, y=self._y)
            else:
                self._solver.warm_start(x=z0)
            res = self._solver.solve(raise_error=False)
            if res.info.status not in STATUS_SOLVED:
                return res.info.status, None
            self._y = res.y
            return res.info.status, res.x
        solver = self._piqp_for(keep, q)
        status = solver.solve()
        if status != self._piqp_solved:
            return str(status), None
        z = np.zeros(self.nz)  # the slacks of rows left out: 0
        z[self._piqp_vars] = solver.result.x
        return "solved", z

    # --- layout helpers ---------------------------------------------------------------
    def _pack(self, X: np.ndarray, U: np.ndarray, slack=None) -> np.ndarray:
        """z of the QP-stage plan (N, T_q+1, 3), (N, T_q, 2)."""
        z = np.zeros(self.nz)
        T = self._stages
        for i in range(self.num_agents):
            z[self._x_base[i]:self._u_base[i]] = X[i].reshape(-1)
            z[self._u_base[i]:self._u_base[i] + 2 * T] = U[i].reshape(-1)
        if slack is not None:
            z[self.nx:] = slack
        return z

    def _unpack(self, z: np.ndarray):
        """The QP-stage plan of z (``_pack``'s inverse)."""
        T = self._stages
        X = np.stack([z[self._x_base[i]:self._u_base[i]].reshape(T + 1, 3) for i in range(self.num_agents)])
        U = np.stack([z[self._u_base[i]:self._u_base[i] + 2 * T].reshape(T, 2) for i in range(self.num_agents)])
        return X, U

    def _on_qp_stages(self, X: np.ndarray, U: np.ndarray):
        """A plan on every step (N, horizon+1, 3), (N, horizon, 2) at the QP's stages: its
        states there and the control each QP step holds (the fine control it starts with)."""
        return X[:, self._ks], U[:, self._ks[:-1]]

    def _on_every_step(self, X: np.ndarray, U: np.ndarray):
        """A QP-stage plan on every step: each control held over its fine steps, the states
        between QP stages by the exact step from the stage before (``unicycle_step``, zero-
        order hold: on the QP's linearized dynamics where the QP's states are)."""
        if self._stages == self.horizon:
            return X, U
        Xf = np.empty((X.shape[0], self.horizon + 1, 3))
        Xf[:, self._ks] = X
        jb = self._between_from
        Xf[:, self._between] = unicycle_step(X[:, jb], U[:, jb], self._between_dt)
        return Xf, U[:, self._interval]

    def coupling_values(self, X: np.ndarray, references: np.ndarray, margins: np.ndarray):
        """All pairs at once: constraint values c (P, T), Jacobians wrt p_i, p_j (P, T, 2), and
        the bound (P, T): distance c = |p_i - p_j|^2 >= margin^2, homotopy c = g_h <= 0
        (margin inside g_h). With local classes (``solve``'s ``absent``, ``ocp.pair_modes``) a
        pair without g_h is -|p_i - p_j|^2 <= -margin^2, or a row out of the QP (DROPPED_ROW)."""
        pi, pj = X[self._pair_i, 1:, :2], X[self._pair_j, 1:, :2]
        if self.coupling == "distance":
            return (*distance_constraint_values(pi, pj), margins ** 2)
        g, dgi, dgj = homotopy_constraint_values(pi, pj, references[self._pair_i, 1:], margins, self.epsilon)
        bound = np.zeros_like(g)
        if self._modes is not None:
            modes = self._modes
            d = modes == PAIR_DISTANCE
            if d.any():
                c, ji, jj = distance_constraint_values(pi[d], pj[d])
                g[d], dgi[d], dgj[d], bound[d] = -c, -ji, -jj, -margins[d] ** 2
            out = modes == PAIR_DROPPED
            g[out], dgi[out], dgj[out] = -DROPPED_ROW, 0.0, 0.0
        return g, dgi, dgj, bound

    def obstacle_values(self, X: np.ndarray, references: np.ndarray, obstacles: np.ndarray,
                        margins: np.ndarray):
        """The rows against predicted agents (Q groups, T): values c, Jacobians wrt p_i
        (Q, T, 2) and bounds: distance c = |p_i - o|^2 >= margin^2, homotopy c = g_h^{io} <= 0.
        ``obstacles`` (O, T+1, 2), ``margins`` (N, O, T) (``ocp.obstacle_margins``)."""
        pi, po = X[self._obs_i, 1:, :2], obstacles[self._obs_o, 1:]
        m = margins[self._obs_i, self._obs_o]
        c, ji, _ = distance_constraint_values(pi, po)
        bound = m ** 2
        if not self._obs_distance.all():
            h = ~self._obs_distance
            g, dgi, _ = homotopy_constraint_values(pi[h], po[h], references[self._obs_i[h], 1:],
                                                   np.minimum(self.beta_r, m[h]), self.epsilon)
            c, ji, bound = c.copy(), ji.copy(), bound.copy()
            c[h], ji[h], bound[h] = g, dgi, 0.0
            if self._absent is not None and self._absent[1] is not None:
                out = h & np.asarray(self._absent[1], bool)[self._obs_i, self._obs_o]
                c[out], ji[out] = -DROPPED_ROW, 0.0  # no g_h against an agent outside the neighbourhood
        return c, ji, bound

    def violation(self, X: np.ndarray, references: np.ndarray, margins) -> float:
        """Largest violation of the players' nonlinear coupling constraints."""
        return self._worst_violation((self.coupling_values(X, references, np.asarray(margins, float)), None))

    def _worst_violation(self, values: tuple) -> float:
        """The largest violation of the players' coupling rows (the check a step must pass);
        the rows against predicted agents are soft (``obstacle_values``, ``intrusion``)."""
        (c, _, _, bound), _ = values
        v = (bound - c) if self.coupling == "distance" else (c - bound)
        return float(np.max(v, initial=0.0))

    def _set_first_control(self, first_control) -> None:
        """u_0's bounds: the limits, or the box ``first_control`` = (lower, upper), each (N, 2)
        (``mpc.first_control_box``), as the control rows' bounds (OSQP) and the variables'
        (PIQP)."""
        box = self._limits_box if first_control is None else tuple(np.asarray(b, float) for b in first_control)
        if all(np.array_equal(a, b) for a, b in zip(box, self._u0_box)):
            return
        self._u0_box = box
        self._l[self._u0_rows], self._u[self._u0_rows] = box
        if self.qp_solver != "osqp":
            self._x_bounds[0][self._u0_cols], self._x_bounds[1][self._u0_cols] = box

    # --- one RTI step -------------------------------------------------------------------
    def solve(self, x_init: np.ndarray, references: np.ndarray, initial_states: np.ndarray,
              initial_commands: np.ndarray, max_steps: int | None = None,
              obstacles: np.ndarray | None = None, patient: bool = False,
              absent=None, first_control=None) -> OcpSolution:
        """Up to ``game.rti_iterations`` (or ``max_steps``) QP steps from the initial guess,
        away from the predicted agents' positions ``obstacles`` (O, T+1, 2). ``patient``: the
        retry of a tick that would otherwise fall back: PATIENT_STEPS times the steps, and no
        giving up on a slowly contracting violation (robots jammed at their margins need more
        than a few steps), only once PATIENT_WINDOW steps in a row have not brought it below
        PATIENT_PROGRESS times the lowest before them (a solve that swings between two
        linearizations: at N = 12, 9 steps for nothing a third of the time). The solution
        holds the last iterate even when the candidate fails (``success`` False): the homotopy
        game continues from it at the next tick. ``absent``: local classes, (players (N, N),
        predicted agents (N, O)) bool, True where the second is outside the first's
        neighbourhood (``ocp.pair_modes``); None: every pair present. ``first_control``:
        u_0's box (``_set_first_control``)."""
        start = time.perf_counter()
        self._set_first_control(first_control)
        self._absent = absent
        self._modes = None if absent is None else pair_modes(self.pairs, absent[0])
        x_init = np.asarray(x_init, float)
        references = np.asarray(references, float)
        Xb, Ub = np.array(initial_states, float), np.array(initial_commands, float)
        Xb[:, 0] = x_init
        margins = np.array(coupling_margins(x_init, self.pairs, self._full_margin, self._pair_ramp, self.horizon))
        self._obs = None
        if self.obstacle_rows:
            self._obs = np.asarray(obstacles, float)
            self._obs_margins = obstacle_margins(x_init, self._obs, self._obstacle_margin, self._ramp)
        violation = np.inf
        steps = max(1, self.game.rti_iterations if max_steps is None else max_steps)
        if patient:
            steps *= PATIENT_STEPS
        values = None  # the coupling values at Xb, when the check after a step computed them
        checked = []  # the violation after each checked step (a patient solve's progress)
        for step in range(steps):
            self.last_steps = step + 1  # QP steps of the last solve (diagnostics and tests)
            status, Xb, Ub, slack = self._step(x_init, references, Xb, Ub, margins, values)
            values = None
            if status not in STATUS_SOLVED or not np.all(np.isfinite(Xb)):
                break
            self.last_slack = slack  # the L1 slacks of the last QP (for diagnostics and tests)
            if self.game.rti_early_exit or step == steps - 1:  # else only the last is checked
                values = self._values(Xb, references, margins)  # the next step's too
                previous, violation = violation, self._worst_violation(values)
                if self.game.rti_early_exit and violation <= self.game.rti_violation_tolerance:
                    break  # the nonlinear check passes: no further step this tick
                if self.game.rti_early_exit and not patient and (
                        violation > self.game.rti_min_contraction * previous
                        or violation > self.game.rti_give_up_violation):
                    break  # not converging fast enough to pass this tick: give up the candidate
                checked.append(violation)
                if (self.game.rti_early_exit and patient and len(checked) > PATIENT_WINDOW
                        and min(checked[-PATIENT_WINDOW:]) >= PATIENT_PROGRESS * min(checked[:-PATIENT_WINDOW])):
                    break  # a patient solve that no longer makes progress
        self.last_violation = violation  # after the last checked step (inf: none checked)
        elapsed = time.perf_counter() - start
        ok = status in STATUS_SOLVED and violation <= self.game.rti_violation_tolerance
        cost = (potential(Xb, Ub, references, self.weights) if ok else np.inf)
        intrusion = (obstacle_intrusion(Xb, self._obs, self._obs_margins) if self.obstacle_rows else 0.0)
        return OcpSolution(ok, 0 if ok else -2, float(cost), Xb, Ub, elapsed, self.solver_name, intrusion)

    def _values(self, X, references, margins):
        """(coupling_values, obstacle_values or None) at X for this solve."""
        obs = (self.obstacle_values(X, references, self._obs, self._obs_margins)
               if self.obstacle_rows else None)
        return self.coupling_values(X, references, margins), obs

    def _step(self, x_init, references, Xb, Ub, margins, values=None):
        """One QP step around (Xb, Ub), on every step; ``values``: ``_values`` at Xb, if known.
        The QP is on its stages (``qp_stage_times``): the values there, the returned plan on
        every step again (``_on_every_step``)."""
        N, T = self.num_agents, self._stages
        if values is None:
            values = self._values(Xb, references, margins)
        X_every, U_every = Xb, Ub
        Xb, Ub = self._on_qp_stages(Xb, Ub)
        vals = self._vals
        l, u = self._l, self._u
        # initial state
        r0 = self._rows["init"]
        l[r0:r0 + 3 * N] = u[r0:r0 + 3 * N] = x_init.reshape(-1)
        # dynamics
        nxt, jx, ju = unicycle_step_with_jacobians(Xb[:, :-1], Ub, self._dt_q)   # (N, T, 3, ...)
        ent = np.empty((N, T, 3, 6))
        ent[..., 0] = 1.0
        ent[..., 1:4] = -jx
        ent[..., 4:6] = -ju
        vals[self._dyn_entries:self._dyn_end] = ent.reshape(-1)
        rhs = nxt - np.einsum("ntab,ntb->nta", jx, Xb[:, :-1]) - np.einsum("ntab,ntb->nta", ju, Ub)
        rd = self._rows["dyn"]
        l[rd:rd + 3 * N * T] = u[rd:rd + 3 * N * T] = rhs.reshape(-1)
        # coupling, every pair at once (rows pair-major, then k; entries p_i, p_j, slack)
        rp, rs = self._rows["pair"], self._rows["slack"]
        kq = self._kq
        (c, ji, jj, bound), obs = values
        c, ji, jj, bound = c[:, kq], ji[:, kq], jj[:, kq], bound[:, kq]
        screen = self.game.rti_screen_distance
        # screening: rows satisfied by more than rti_screen_distance metres stay out of the QP
        if self.coupling == "distance":  # how far each row is satisfied [m]
            sat = np.sqrt(c) - np.sqrt(bound)
        else:
            sat = bound - c
            if self._modes is not None:  # a pair's distance row (local classes), in metres
                d = self._modes == PAIR_DISTANCE
                sat[d] = np.sqrt(np.maximum(-c[d], 0.0)) - np.sqrt(-bound[d])
        keep = sat < screen
        if self._off_stride is not None:  # rows off the stride: in the QP only when near their bound
            near = sat < STRIDE_DENSE_DISTANCE
            dense = near.copy()  # ... or a stage next to one that is (within the stride)
            for shift in range(1, self._row_stride):
                dense[:, shift:] |= near[:, :-shift]
                dense[:, :-shift] |= near[:, shift:]
            keep &= ~self._off_stride | dense
        P_ = len(self.pairs)
        ent = np.empty((P_, T, 5))
        ent[..., 0:2], ent[..., 2:4], ent[..., 4] = ji, jj, self._slack_sign
        vals[self._pair_start:self._pair_end] = ent.reshape(-1)
        lin = (c - np.einsum("pkc,pkc->pk", ji, Xb[self._pair_i, 1:, :2])
               - np.einsum("pkc,pkc->pk", jj, Xb[self._pair_j, 1:, :2]))
        ro = rp + P_ * T  # the rows against predicted agents follow the pairs'
        if self.coupling == "distance":
            l[rp:ro], u[rp:ro] = (bound - lin).reshape(-1), np.inf
        else:
            l[rp:ro], u[rp:ro] = -np.inf, (bound - lin).reshape(-1)
        keep = keep.reshape(-1)
        if obs is not None:
            co, jo, bo = obs[0][:, kq], obs[1][:, kq], obs[2][:, kq]
            dist = self._obs_distance[:, None]
            keep_o = np.where(dist, np.sqrt(np.maximum(co, 0.0)) - np.sqrt(np.maximum(bo, 0.0)) < screen,
                              bo - co < screen)
            ento = np.empty((len(co), T, 3))
            ento[..., 0:2], ento[..., 2] = jo, np.where(dist, 1.0, -1.0)
            vals[self._pair_end:self._obs_end] = ento.reshape(-1)
            rhs = (bo - co + np.einsum("qkc,qkc->qk", jo, Xb[self._obs_i, 1:, :2])).reshape(-1)
            d = np.repeat(self._obs_distance, T)
            l[ro:rs], u[ro:rs] = np.where(d, rhs, -np.inf), np.where(d, np.inf, rhs)
            keep = np.concatenate([keep, keep_o.reshape(-1)])
        # references in the cost
        q = self._q.copy()
        q[self._position_index] = -2.0 * (self._lump @ (self._wk * references))
        self.last_rows = (int(keep.sum()), keep.size)  # coupling rows in the QP / in all
        status, z = self._solve_qp(q, self._pack(Xb, Ub), keep)
        if z is None:
            return status, X_every, U_every, None
        X, U = self._unpack(z)
        U = np.clip(U, *self.limits.bounds())
        U[:, 0] = np.clip(U[:, 0], *self._u0_box)
        return (status, *self._on_every_step(X, U), z[self.nx:])

    def guess_from_references(self, x_init: np.ndarray, references: np.ndarray):
        return guess_from_references(x_init, references, self.dt, self.limits)
