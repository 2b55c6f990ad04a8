"""Potential-game OCPs (MathematicalProgram / OSQP), no Drake systems."""

from __future__ import annotations


def make_ocp(num_agents, control, limits, weights, game, coupling="distance", beta_r=1.0,
             epsilon=1e-6, with_distance=False, obstacles=0, obstacle_margin=None):
    """The OCP for ``game.solver``: SNOPT/IPOPT (``ocp.PotentialGameOcp``) or SQP-RTI, for
    ``num_agents`` players and ``obstacles`` predicted agents (data; kept ``obstacle_margin``
    (T,) away). ``with_distance``: also build, as ``ocp.distance_variant``, the same OCP with
    the baseline's distance constraints (the homotopy game's free candidate); else it is None
    (or the OCP itself, when its coupling is the distance)."""
    if game.solver == "sqp-rti":
        from .sqp_rti import SqpRtiOcp as Ocp
    else:
        from .ocp import PotentialGameOcp as Ocp
    extra = {"obstacles": obstacles, "obstacle_margin": obstacle_margin}
    ocp = Ocp(num_agents, control, limits, weights, game, coupling, beta_r, epsilon, **extra)
    ocp.distance_variant = ocp if coupling == "distance" else (
        Ocp(num_agents, control, limits, weights, game, "distance", **extra) if with_distance else None)
    return ocp
