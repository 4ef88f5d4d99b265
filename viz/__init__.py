"""Rerun logging of an episode: the house, the robot, paths, camera images, plan, actions, scene graph, metrics.

`viz` reads the data types of the other packages (World, Robot, SceneGraph, plans) and owns
no logic. Modules, one job each:

* viz.camera     robot and top-down camera images (PyBullet tiny renderer, RGB uint8 arrays)
* viz.scene      what to draw, read from the world and robot (boxes with poses and states, link chain)
* viz.style      colours and labels (per kind, tinted by state)
* viz.text       the instruction/plan markdown and the action log lines
* viz.blueprint  entity paths and the default viewer layout
* viz.recording  `EpisodeRecorder`, which writes the .rrd file

`EpisodeRecorder` is importable from here; rerun is only imported when it is used.
"""

from __future__ import annotations

from typing import Any

__all__ = ["EpisodeRecorder"]


def __getattr__(name: str) -> Any:
    if name == "EpisodeRecorder":
        from viz.recording import EpisodeRecorder

        return EpisodeRecorder
    raise AttributeError(f"module 'viz' has no attribute {name!r}")
