"""A run in Drake's Meshcat (issue 18): robots as discs with a heading marker and a name plate,
goals, each player's planned horizon, the tick's K candidate paths with the selected one
highlighted, agents we don't command in grey, a red flash where a pair is in contact.

Every tick is recorded as it is drawn, so ``html()`` gives one self-contained replay page
(``Meshcat.StaticHtml``) and the live viewer gets the replay when the run ends. The server
listens on 127.0.0.1 only.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import Cylinder, Box, Meshcat, MeshcatAnimation, MeshcatParams, Mesh, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from .metrics import pairs
from .view import CONTACT, DISC_HEIGHT, TickView, agent_colors, rgb

ROOT = "/homogame"
PLATE = (0.6, 0.26)         # name plate [m]
HORIZON_WIDTH = 0.14        # the planned horizon: a translucent band [m]
SELECTED_WIDTH = 0.05       # the selected candidate's path: a solid ribbon [m]
CONTACT_HEIGHT = 0.3        # the red glow round a pair in contact [m]


def start_meshcat() -> Meshcat:
    """A Meshcat server on 127.0.0.1 (the first free port from 7000)."""
    return Meshcat(MeshcatParams(host="127.0.0.1"))


def _rgba(hex_color: str, alpha: float = 1.0) -> Rgba:
    return Rgba(*rgb(hex_color), alpha)


def ribbon(points: np.ndarray, width: float, z: float):
    """A flat strip ``width`` wide along a polyline (M, 2) at height z: (vertices (3, 2M),
    faces (3, 2M-2)) for ``Meshcat.SetTriangleMesh``."""
    p = np.asarray(points, float)
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-9])
    p = p[keep]
    if len(p) < 2:
        return None
    tangent = np.gradient(p, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    side = 0.5 * width * np.column_stack([-tangent[:, 1], tangent[:, 0]])
    xy = np.vstack([p + side, p - side])                 # left edge, then right edge
    vertices = np.column_stack([xy, np.full(len(xy), z)]).T
    M = len(p)
    k = np.arange(M - 1)
    faces = np.hstack([np.stack([k, k + 1, M + k]), np.stack([k + 1, M + k + 1, M + k])]).astype(np.int32)
    return np.asfortranarray(vertices), np.asfortranarray(faces)


def _name_plate(folder: Path, name: str, color: str) -> Mesh:
    """A flat plate with ``name`` written on it (an OBJ with a PNG texture in ``folder``)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(PLATE[0] * 4, PLATE[1] * 4), dpi=100)
    fig.text(0.5, 0.5, name, ha="center", va="center", fontsize=64, color=color, weight="bold")
    fig.savefig(folder / f"{name}.png", facecolor="white")
    plt.close(fig)
    (folder / f"{name}.mtl").write_text(f"newmtl plate\nKa 1 1 1\nKd 1 1 1\nd 1\nmap_Kd {name}.png\n")
    w, h = PLATE[0] / 2, PLATE[1] / 2
    (folder / f"{name}.obj").write_text(
        f"mtllib {name}.mtl\nv {-w} {-h} 0\nv {w} {-h} 0\nv {w} {h} 0\nv {-w} {h} 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl plate\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    return Mesh(str(folder / f"{name}.obj"))


class RunScene:
    """Draws a scenario's TickViews in ``meshcat`` (default: a new server on 127.0.0.1),
    recording each at its time."""

    def __init__(self, scenario, meshcat: Meshcat | None = None):
        self.scenario = scenario
        self.meshcat = m = meshcat if meshcat is not None else start_meshcat()
        self._names = scenario.agent_names
        self._colors = agent_colors(scenario)
        self._r = r = scenario.simulation.robot_radius
        self._fps = 1.0 / scenario.control.dt
        self._last_tick = None     # the folder of the last tick's plans
        self._contact_on: dict = {}  # pair -> shown now
        m.Delete(ROOT)
        with tempfile.TemporaryDirectory() as folder:  # Meshcat reads the plates at once
            for agent, color in zip(scenario.agents, self._colors):
                body = f"{ROOT}/agents/{agent.name}"
                m.SetObject(f"{body}/disc", Cylinder(r, DISC_HEIGHT), _rgba(color))
                m.SetTransform(f"{body}/disc", RigidTransform([0, 0, DISC_HEIGHT / 2]))
                m.SetObject(f"{body}/heading", Box(r, 0.07, 0.03), Rgba(0.05, 0.05, 0.05, 1))
                m.SetTransform(f"{body}/heading", RigidTransform([r / 2, 0, DISC_HEIGHT + 0.015]))
                m.SetObject(f"{ROOT}/names/{agent.name}", _name_plate(Path(folder), agent.name, color))
                goal = f"{ROOT}/goals/{agent.name}"
                m.SetObject(f"{goal}/pad", Cylinder(r, 0.01), _rgba(color, 0.35))
                m.SetObject(f"{goal}/pole", Cylinder(0.015, 0.5), _rgba(color))
                m.SetTransform(f"{goal}/pole", RigidTransform([0, 0, 0.25]))
                m.SetObject(f"{goal}/flag", Sphere(0.07), _rgba(color))
                m.SetTransform(f"{goal}/flag", RigidTransform([0, 0, 0.5]))
                m.SetTransform(goal, RigidTransform([*agent.goal, 0.0]))
        self._aim_camera()
        m.StartRecording(self._fps, True)
        for i, j in pairs(self.scenario.num_agents):
            m.SetObject(self._contact_path(i, j), Cylinder(2 * r, CONTACT_HEIGHT), _rgba(CONTACT, 0.45))
            m.SetProperty(self._contact_path(i, j), "visible", False, 0.0)

    def _contact_path(self, i: int, j: int) -> str:
        return f"{ROOT}/contacts/{self._names[i]}-{self._names[j]}"

    def _aim_camera(self) -> None:
        pts = np.array([p for a in self.scenario.agents for p in (a.start[:2], a.goal)], float)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre, extent = (lo + hi) / 2, float(max(hi - lo)) + 1.0
        self.meshcat.SetCameraPose([centre[0], centre[1] - 0.32 * extent, 0.6 * extent],
                                   [centre[0], centre[1], 0.0])

    def draw(self, view: TickView) -> None:
        """Show (and record at ``view.t``) one tick."""
        m, t = self.meshcat, view.t
        for n, name in enumerate(self._names):
            x, y, theta = view.states[n]
            m.SetTransform(f"{ROOT}/agents/{name}", RigidTransform(RotationMatrix.MakeZRotation(theta),
                                                                   [x, y, 0.0]), t)
            m.SetTransform(f"{ROOT}/names/{name}", RigidTransform([x, y + self._r + 0.25, 0.45]), t)
        self._draw_plans(view)
        touching = {(i, j) for i, j, _ in view.contacts}
        for i, j in pairs(self.scenario.num_agents):
            path, on = self._contact_path(i, j), (i, j) in touching
            if on:  # a red glow round the pair while they touch
                a, b = view.states[i, :2], view.states[j, :2]
                m.SetTransform(path, RigidTransform([*(a + b) / 2, CONTACT_HEIGHT / 2]), t)
            if on != self._contact_on.get((i, j), False):
                m.SetProperty(path, "visible", on, t)
            self._contact_on[(i, j)] = on

    def _draw_plans(self, view: TickView) -> None:
        """This tick's horizons, candidates and selection, in a folder of its own shown from
        this tick to the next."""
        m, t = self.meshcat, view.t
        if self._last_tick is not None:
            m.SetProperty(self._last_tick, "visible", False, t)
            self._last_tick = None
        if not (view.horizons or view.candidates or view.selected):
            return
        folder = f"{ROOT}/plans/t{int(round(t * self._fps)):05d}"
        for n, name in enumerate(self._names):
            color = self._colors[n]
            paths = [c[n] for c in view.candidates if n in c]
            if paths:
                start = np.hstack([np.vstack([p[:-1].T, np.full(len(p) - 1, 0.02)]) for p in paths])
                end = np.hstack([np.vstack([p[1:].T, np.full(len(p) - 1, 0.02)]) for p in paths])
                m.SetLineSegments(f"{folder}/{name}/candidates", start, end, 1.0, _rgba(color, 0.55))
            for part, points, width, alpha, z in (("horizon", view.horizons.get(n), HORIZON_WIDTH, 0.4, 0.03),
                                                  ("selected", view.selected.get(n), SELECTED_WIDTH, 1.0, 0.04)):
                strip = ribbon(points, width, z) if points is not None else None
                if strip is not None:
                    m.SetTriangleMesh(f"{folder}/{name}/{part}", *strip, _rgba(color, alpha))
        if t > 0:
            m.SetProperty(folder, "visible", False, 0.0)
        m.SetProperty(folder, "visible", True, t)
        self._last_tick = folder

    def publish(self) -> None:
        """Hand the recording to the viewer (played once, then held at the end)."""
        m = self.meshcat
        m.StopRecording()
        animation: MeshcatAnimation = m.get_mutable_recording()
        animation.set_loop_mode(MeshcatAnimation.LoopMode.kLoopOnce)
        animation.set_clamp_when_finished(True)
        m.PublishRecording()

    def html(self) -> str:
        """The recorded run as one self-contained HTML page (offline, with the time slider)."""
        self.publish()
        return self.meshcat.StaticHtml()
