"""The unicycle model, defined once (paper section V, eq. dynamics).

Continuous time:  x' = v cos(theta),  y' = v sin(theta),  theta' = omega.

The plant (``UnicycleRobot``) integrates ``unicycle_derivatives``. Every OCP uses
``unicycle_step``: the exact flow of the same ODE over one step Delta with the control held
constant (zero-order hold), so a plan rolled through the Simulator lands on the OCP's
predicted states (up to integrator accuracy):

    x+ = x + v Delta sinc(a) cos(theta + a),   y+ = y + v Delta sinc(a) sin(theta + a),
    theta+ = theta + omega Delta,              a = omega Delta / 2,  sinc(a) = sin(a)/a.
"""

from __future__ import annotations

import numpy as np

STATE_SIZE = 3  # [x, y, theta]
INPUT_SIZE = 2  # [v, omega]

_SERIES_LIMIT = 1e-3


def unicycle_derivatives(state: np.ndarray, command: np.ndarray) -> np.ndarray:
    """Time derivative [x', y', theta'] of one unicycle."""
    theta = state[2]
    v, omega = command[0], command[1]
    return np.array([v * np.cos(theta), v * np.sin(theta), omega])


def _sinc(a: np.ndarray):
    """sin(a)/a, with a Taylor series near a = 0 (computed only where it is needed); also
    (small, safe) for its derivative."""
    small = np.abs(a) < _SERIES_LIMIT
    safe = np.where(small, 1.0, a)
    s = np.sin(safe) / safe
    if np.any(small):
        a2 = a * a
        s = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, s)
    return s, (small, safe)


def _sinc_derivative(a: np.ndarray, small, safe) -> np.ndarray:
    """d/da sin(a)/a (``_sinc``'s terms), with a Taylor series near a = 0."""
    a2 = a * a
    return np.where(small, -a / 3.0 + a * a2 / 30.0, (safe * np.cos(safe) - np.sin(safe)) / (safe * safe))


def _step_terms(states, commands, dt, derivative: bool = True):
    """What the step and its Jacobians share: next states and the intermediate terms (the
    sinc's derivative only with ``derivative``: the step alone does not need it)."""
    states = np.asarray(states, dtype=float)
    commands = np.asarray(commands, dtype=float)
    theta = states[..., 2]
    v = commands[..., 0]
    omega = commands[..., 1]
    a = 0.5 * omega * dt
    s, terms = _sinc(a)
    ds = _sinc_derivative(a, *terms) if derivative else None
    phi = theta + a
    c, sn = np.cos(phi), np.sin(phi)
    dist = v * dt * s
    nxt = np.empty(np.broadcast_shapes(states.shape, commands.shape[:-1] + (3,)))
    nxt[..., 0] = states[..., 0] + dist * c
    nxt[..., 1] = states[..., 1] + dist * sn
    nxt[..., 2] = theta + omega * dt
    return nxt, v, s, ds, c, sn, dist


def unicycle_step(states: np.ndarray, commands: np.ndarray, dt: float) -> np.ndarray:
    """Exact zero-order-hold step of ``unicycle_derivatives``; arrays of shape (..., 3), (..., 2)."""
    return _step_terms(states, commands, dt, derivative=False)[0]


def unicycle_step_with_jacobians(states: np.ndarray, commands: np.ndarray, dt: float):
    """Next states and the Jacobians d(next)/d(state) (..., 3, 3) and d(next)/d(command) (..., 3, 2)."""
    nxt, v, s, ds, c, sn, dist = _step_terms(states, commands, dt)

    shape = nxt.shape[:-1]
    jx = np.zeros(shape + (3, 3))
    jx[..., 0, 0] = 1.0
    jx[..., 1, 1] = 1.0
    jx[..., 2, 2] = 1.0
    jx[..., 0, 2] = -dist * sn
    jx[..., 1, 2] = dist * c

    ju = np.zeros(shape + (3, 2))
    ju[..., 0, 0] = dt * s * c
    ju[..., 1, 0] = dt * s * sn
    # d/domega: a = omega dt / 2, so da/domega = dt / 2.
    dd_domega = v * dt * ds * 0.5 * dt
    ju[..., 0, 1] = dd_domega * c - dist * sn * 0.5 * dt
    ju[..., 1, 1] = dd_domega * sn + dist * c * 0.5 * dt
    ju[..., 2, 1] = dt
    return nxt, jx, ju


def rollout(state0: np.ndarray, commands: np.ndarray, dt: float) -> np.ndarray:
    """States x_0..x_T under commands u_0..u_{T-1}: (..., 3), (..., T, 2) -> (..., T+1, 3)."""
    commands = np.asarray(commands, dtype=float)
    T = commands.shape[-2]
    states = np.empty(commands.shape[:-2] + (T + 1, STATE_SIZE))
    states[..., 0, :] = state0
    # theta does not depend on x, y: the headings first, then every step's displacement at
    # once, summed left to right (the same additions as stepping one step at a time).
    states[..., 1:, 2] = commands[..., 1] * dt
    states[..., 2] = np.cumsum(states[..., 2], axis=-1)
    at_origin = np.zeros_like(states[..., :-1, :])  # x_k, y_k = 0: the step's displacement
    at_origin[..., 2] = states[..., :-1, 2]
    states[..., 1:, :2] = unicycle_step(at_origin, commands, dt)[..., :2]
    states[..., :2] = np.cumsum(states[..., :2], axis=-2)
    return states


def wrap_angle(angle):
    """Angle wrapped to (-pi, pi]."""
    return np.arctan2(np.sin(angle), np.cos(angle))
