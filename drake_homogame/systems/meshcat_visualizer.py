"""MeshcatRunVisualizer: draws every tick in Meshcat (``meshcat_view.RunScene``)."""

from __future__ import annotations

from .observer import TickObserver


class MeshcatRunVisualizer(TickObserver):
    """A TickObserver that hands each tick's view to ``scene`` (a ``RunScene``), which shows
    and records it."""

    def __init__(self, scenario, diagnostic_fields, scene):
        super().__init__(scenario, diagnostic_fields)
        self._scene = scene

    def publish(self, context) -> None:
        self._scene.draw(self.view(context))
