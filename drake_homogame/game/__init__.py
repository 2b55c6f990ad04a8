"""Potential-game OCPs (MathematicalProgram / OSQP), no Drake systems."""

from __future__ import annotations


def make_ocp(num_agents, control, limits, weights, game, coupling="distance", beta_r=1.0,
             epsilon=1e-6):
    """The OCP for ``game.solver``: SNOPT/IPOPT (``ocp.PotentialGameOcp``) or SQP-RTI."""
    if game.solver == "sqp-rti":
        from .sqp_rti import SqpRtiOcp
        return SqpRtiOcp(num_agents, control, limits, weights, game, coupling, beta_r, epsilon)
    from .ocp import PotentialGameOcp
    return PotentialGameOcp(num_agents, control, limits, weights, game, coupling, beta_r, epsilon)
