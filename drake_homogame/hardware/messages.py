"""ROS message dicts as rosbridge v2 carries them: geometry_msgs/Twist and TransformStamped."""

from __future__ import annotations

import math

import numpy as np


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw of a quaternion (x, y, z, w): atan2(2(wz + xy), 1 - 2(y^2 + z^2))."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> dict:
    """The rotation about z by ``yaw`` as a geometry_msgs/Quaternion dict."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}


def pose_from_transform(msg: dict) -> np.ndarray:
    """[x, y, yaw] of a geometry_msgs/TransformStamped dict (NaN where a field is missing)."""
    try:
        t, q = msg["transform"]["translation"], msg["transform"]["rotation"]
        x, y = float(t["x"]), float(t["y"])
        yaw = yaw_from_quaternion(float(q["x"]), float(q["y"]), float(q["z"]), float(q["w"]))
    except (KeyError, TypeError, ValueError):
        return np.full(3, np.nan)
    return np.array([x, y, yaw])


def transform_message(pose, stamp: float, frame_id: str = "world", child_frame_id: str = "") -> dict:
    """A geometry_msgs/TransformStamped dict of pose [x, y, yaw] at ``stamp`` seconds."""
    sec = int(math.floor(stamp))
    return {"header": {"stamp": {"sec": sec, "nanosec": int((stamp - sec) * 1e9)},
                       "frame_id": frame_id},
            "child_frame_id": child_frame_id,
            "transform": {"translation": {"x": float(pose[0]), "y": float(pose[1]), "z": 0.0},
                          "rotation": quaternion_from_yaw(float(pose[2]))}}


def twist_message(v: float, omega: float) -> dict:
    """A geometry_msgs/Twist dict: forward speed v [m/s], yaw rate omega [rad/s]."""
    return {"linear": {"x": float(v), "y": 0.0, "z": 0.0},
            "angular": {"x": 0.0, "y": 0.0, "z": float(omega)}}


def command_from_twist(msg: dict) -> np.ndarray:
    """[v, omega] of a geometry_msgs/Twist dict (NaN where a field is missing)."""
    try:
        return np.array([float(msg["linear"]["x"]), float(msg["angular"]["z"])])
    except (KeyError, TypeError, ValueError):
        return np.full(2, np.nan)
