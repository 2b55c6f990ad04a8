"""A tick as Foxglove's well-known messages (issue 18), for its 3D panel: what Meshcat shows
(``view.TickView``), built with the ``foxglove-sdk`` package's message types and written by
``McapRunLog.write_foxglove`` beside the plain JSON channels.

Topics: ``/tf`` (``foxglove.FrameTransform``, world -> each agent), ``/<agent>/world_pose``
(``foxglove.PoseInFrame``), ``/scene`` (``foxglove.SceneUpdate``: agents as discs with a
heading arrow and their names, goals, a red disc where a pair is in contact) and ``/plans``
(``foxglove.SceneUpdate``: each player's horizon, the K candidates, the selected one thick).
"""

from __future__ import annotations

import math

import foxglove.messages as fm

from .view import CONTACT, DISC_HEIGHT, TickView, agent_colors, rgb

WORLD = "world"


def _color(hex_color: str, alpha: float = 1.0) -> fm.Color:
    r, g, b = rgb(hex_color)
    return fm.Color(r=r, g=g, b=b, a=alpha)


def _yaw(theta: float) -> fm.Quaternion:
    return fm.Quaternion(z=math.sin(theta / 2), w=math.cos(theta / 2))


def _pose(x: float, y: float, z: float = 0.0, theta: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=float(z)), orientation=_yaw(theta))


def _line(points, thickness: float, color: fm.Color, z: float) -> fm.LinePrimitive:
    return fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, pose=_pose(0, 0), thickness=thickness,
                            points=[fm.Point3(x=float(x), y=float(y), z=z) for x, y in points], color=color)


def foxglove_messages(scenario, view: TickView, stamp: fm.Timestamp, dt: float) -> list:
    """(topic, message) pairs for one tick; entities of a tick replace the last tick's."""
    names, colors = scenario.agent_names, agent_colors(scenario)
    r = scenario.simulation.robot_radius
    out, agents, plans = [], [], []
    for n, (agent, color) in enumerate(zip(scenario.agents, colors)):
        x, y, theta = (float(v) for v in view.states[n])
        out.append(("/tf", fm.FrameTransform(
            timestamp=stamp, parent_frame_id=WORLD, child_frame_id=agent.name,
            translation=fm.Vector3(x=x, y=y), rotation=_yaw(theta))))
        out.append((f"/{agent.name}/world_pose", fm.PoseInFrame(timestamp=stamp, frame_id=WORLD,
                                                               pose=_pose(x, y, 0, theta))))
        agents.append(fm.SceneEntity(
            timestamp=stamp, frame_id=WORLD, id=f"agent/{agent.name}",
            cylinders=[fm.CylinderPrimitive(pose=_pose(x, y, DISC_HEIGHT / 2), bottom_scale=1, top_scale=1,
                                            size=fm.Vector3(x=2 * r, y=2 * r, z=DISC_HEIGHT), color=_color(color))],
            arrows=[fm.ArrowPrimitive(pose=_pose(x, y, DISC_HEIGHT + 0.02, theta), shaft_length=0.7 * r,
                                      shaft_diameter=0.05, head_length=0.15, head_diameter=0.12,
                                      color=_color("#111111"))],
            texts=[fm.TextPrimitive(pose=_pose(x, y, DISC_HEIGHT + 0.35), billboard=True, font_size=14,
                                    scale_invariant=True, color=_color(color), text=agent.name)]))
        agents.append(fm.SceneEntity(
            timestamp=stamp, frame_id=WORLD, id=f"goal/{agent.name}",
            cylinders=[fm.CylinderPrimitive(pose=_pose(*agent.goal, 0.005), bottom_scale=1, top_scale=1,
                                            size=fm.Vector3(x=2 * r, y=2 * r, z=0.01), color=_color(color, 0.35))],
            spheres=[fm.SpherePrimitive(pose=_pose(*agent.goal, 0.1), size=fm.Vector3(x=0.14, y=0.14, z=0.14),
                                        color=_color(color))]))
        lines = [_line(c[n], 0.015, _color(color, 0.5), 0.02) for c in view.candidates if n in c]
        if n in view.horizons:
            lines.append(_line(view.horizons[n], 0.12, _color(color, 0.4), 0.03))
        if n in view.selected:
            lines.append(_line(view.selected[n], 0.05, _color(color), 0.04))
        plans.append(fm.SceneEntity(timestamp=stamp, frame_id=WORLD, id=f"plan/{agent.name}", lines=lines))
    for i, j, _ in view.contacts:  # shown for one tick, renewed while the pair touches
        mid = (view.states[i, :2] + view.states[j, :2]) / 2
        agents.append(fm.SceneEntity(
            timestamp=stamp, frame_id=WORLD, id=f"contact/{names[i]}-{names[j]}",
            lifetime=fm.Duration(0, int(dt * 1e9)),
            cylinders=[fm.CylinderPrimitive(pose=_pose(*mid, 0.01), bottom_scale=1, top_scale=1,
                                            size=fm.Vector3(x=4 * r, y=4 * r, z=0.02), color=_color(CONTACT, 0.6))]))
    out.append(("/scene", fm.SceneUpdate(entities=agents)))
    out.append(("/plans", fm.SceneUpdate(entities=plans)))
    return out
