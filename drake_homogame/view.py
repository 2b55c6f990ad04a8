"""What one tick of a run shows (issue 18): the poses, each player's planned horizon, the
planner's K candidates and the one the game selected, the pairs in contact. Meshcat
(``meshcat_view``), the Foxglove channels of the MCAP log (``foxglove_scene``) and the
figures (``plotting``) draw the same things in the same colours. numpy only.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Optional

import numpy as np

from .metrics import pair_distances, pairs
from .prediction import Roles
from .references import arc_lengths, path_progress, points_at_arc_length

# matplotlib's tab10, the robots' colours everywhere; the agents we don't command are grey
TAB10 = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
         "#bcbd22", "#17becf")
UNCOMMANDED = ("#8a8a8a", "#505050", "#b4b4b4")  # greys, in turn
CONTACT = "#e0102f"  # a pair closer than the collision distance
DISC_HEIGHT = 0.12  # [m] how tall a robot's disc is drawn in 3D (Meshcat, Foxglove)
DRAW_SPACING = 0.2   # m between the points of a drawn path (the planner's are ~5 cm apart)


def rgb(hex_color: str) -> tuple[float, float, float]:
    """'#rrggbb' -> (r, g, b) in [0, 1]."""
    return tuple(int(hex_color[k:k + 2], 16) / 255.0 for k in (1, 3, 5))


def agent_colors(scenario) -> list[str]:
    """Per agent: its robot colour (tab10, by robot), a grey for an agent we don't command."""
    colors, robot, other = [], 0, 0
    for driven in scenario.game_driven():
        colors.append(TAB10[robot % len(TAB10)] if driven else UNCOMMANDED[other % len(UNCOMMANDED)])
        robot, other = robot + int(driven), other + int(not driven)
    return colors


@dc.dataclass(frozen=True)
class TickView:
    """One tick: ``states`` (N, 3); ``horizons`` {agent: (M, 2) planned positions from now};
    ``candidates``: Pi_top, per candidate {agent: (M, 2) path}; ``selected``: the game's
    choice, {agent: (M, 2) path} (the free candidate: straight lines start to goal; empty on a
    fallback); ``contacts``: (i, j, distance) closer than the collision distance. Paths are
    thinned for drawing (``thin``)."""

    t: float
    states: np.ndarray
    horizons: dict = dc.field(default_factory=dict)
    candidates: tuple = ()
    selected: dict = dc.field(default_factory=dict)
    contacts: tuple = ()


def thin(points: np.ndarray, spacing: float = DRAW_SPACING) -> np.ndarray:
    """A polyline (M, 2) with its points about ``spacing`` apart along it, ends kept."""
    p = np.asarray(points, float)
    if len(p) < 3:
        return p
    s = arc_lengths(p)
    keep = np.flatnonzero(np.diff(np.floor(s / spacing), prepend=-1.0) > 0)
    return p[np.unique(np.append(keep, len(p) - 1))]


def contacts(states: np.ndarray, robot_radius: float) -> tuple:
    """(i, j, distance) of every pair closer than 2 r (states (N, 3))."""
    d = pair_distances(states[None])[0]
    return tuple((i, j, float(d[p])) for p, (i, j) in enumerate(pairs(len(states)))
                 if d[p] < 2.0 * robot_radius)


def tick_view(scenario, t: float, states: np.ndarray, plan=None, prediction: Optional[np.ndarray] = None,
              selected: float = np.nan) -> TickView:
    """The TickView of a tick from what the diagram's ports carry: ``plan`` (the planner's
    HomotopyPlan), ``prediction`` (the controller's ``plan_prediction``: [valid, players'
    positions from the next tick on]) and the game's ``selected`` diagnostic (index into
    Pi_top, K for the free candidate, -1 on a fallback)."""
    states = np.asarray(states, float).reshape(scenario.num_agents, -1)
    players = Roles.of(scenario).players
    horizons = {}
    if prediction is not None and len(prediction) and prediction[0] > 0.5:
        plan_xy = np.asarray(prediction[1:]).reshape(len(players), -1, 2)
        horizons = {int(n): thin(np.vstack([states[n, :2], plan_xy[p]])) for p, n in enumerate(players)}
    top = tuple(plan.top) if plan is not None else ()
    candidates = tuple({int(p.agent): thin(p.points) for p in c.paths} for c in top)
    chosen = {}
    if np.isfinite(selected) and 0 <= selected < len(candidates):
        chosen = candidates[int(selected)]
    elif np.isfinite(selected) and int(selected) == scenario.prefilter.top_k:
        # the free candidate: the straight line to the goal, from the player's progress along it
        for n in players:
            line = np.array([scenario.agents[n].start[:2], scenario.agents[n].goal], float)
            here = points_at_arc_length(line, path_progress(line, states[n, :2]))
            chosen[int(n)] = np.array([here, line[1]])
    return TickView(float(t), states, horizons, candidates, chosen,
                    contacts(states, scenario.simulation.robot_radius))
