"""The default Rerun viewer layout for an episode: 3D house, cameras, scene graph, plan, log and metrics."""

from __future__ import annotations

import rerun.blueprint as rrb

#: Entity paths the recorder writes (see viz/recording.py).
WORLD = "world"
ROOMS = "world/rooms"
WALLS = "world/walls"
FURNITURE = "world/furniture"
OBJECTS = "world/objects"
PERSONS = "world/persons"
ROBOT = "world/robot"
PATH = "world/path"
CAMERA_ROBOT = "camera/robot"
CAMERA_TOP_DOWN = "camera/top_down"
PLAN = "plan"
LOG = "log"
SCENE_GRAPH = "scene_graph"
METRICS = "metrics"


def episode_blueprint() -> rrb.Blueprint:
    """3D view of the house on the left; cameras and the scene graph in the middle; plan, log, metrics right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=WORLD, name="house"),
            rrb.Vertical(
                rrb.Spatial2DView(origin=CAMERA_ROBOT, name="robot camera"),
                rrb.Spatial2DView(origin=CAMERA_TOP_DOWN, name="top-down"),
                rrb.GraphView(origin=SCENE_GRAPH, name="scene graph"),
            ),
            rrb.Vertical(
                rrb.TextDocumentView(origin=PLAN, name="instruction and plan"),
                rrb.TextLogView(origin=LOG, name="actions"),
                rrb.TimeSeriesView(origin=METRICS, name="progress"),
            ),
            column_shares=[3, 2, 2],
        ),
        collapse_panels=False,
    )


__all__ = ["CAMERA_ROBOT", "CAMERA_TOP_DOWN", "FURNITURE", "LOG", "METRICS", "OBJECTS", "PATH", "PERSONS", "PLAN",
           "ROBOT", "ROOMS", "SCENE_GRAPH", "WALLS", "WORLD", "episode_blueprint"]
