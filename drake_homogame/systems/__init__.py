"""Thin Drake LeafSystems around the algorithms (DESIGN.md section 2)."""

from .mpc import PotentialGameMpc
from .robot import UnicycleRobot
from .scripted_agent import ScriptedAgent

__all__ = ["PotentialGameMpc", "UnicycleRobot", "ScriptedAgent"]
