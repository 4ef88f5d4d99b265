"""Rerun recording of one episode: the house, the robot, paths, camera images, plan, action log, graph, metrics.

`EpisodeRecorder` writes an `.rrd` file through its own `rr.RecordingStream` (never the
global one, so several recorders and tests do not interfere). With `spawn=True` it also
streams to a Rerun viewer when one can be opened; without a display or a `rerun`
executable it says why in `notes` and keeps writing the file.

How the episode runner uses it::

    with EpisodeRecorder("out/episode.rrd") as rec:
        rec.log_house(ctx.world)                      # static rooms and walls, furniture and objects at step 0
        rec.log_instruction_and_plan(task.instruction, out.trace, out.subgoals, plan)
        rec.log_scene_graph(extract_scene_graph(ctx.world))
        rec.log_robot(ctx.robot)
        rec.log_cameras(ctx.world, ctx.robot)
        for i, record in enumerate(report.records, 1):   # or live, after each skill
            rec.set_step(i, sim_time)                    # timelines `action` and `sim_time`
            rec.log_path(nav_result.path)                # after a navigate
            rec.log_state(ctx.world)
            rec.log_robot(ctx.robot)
            rec.log_cameras(ctx.world, ctx.robot)
            rec.log_action(i, record.action, record.ok, record.reason, record.check_ok,
                           record.missing, record.unexpected, sim_time)
            rec.log_scalars(subgoals_done, completion)

Entity paths (constants in viz/blueprint.py):

* `world/rooms/<room>`: outline on the floor, labelled (static); `world/walls` (static)
* `world/furniture/<name>` (a hollow carcass as its panels), `world/furniture/<name>/door`
* `world/objects/<name>`, `world/persons/<name>`: boxes coloured and labelled by state
* `world/robot/base` (Transform3D + cylinder), `world/robot/arm` (link chain), `world/robot/joints`,
  `world/robot/ee` (labelled with the held object); `world/path` (the A* path)
* `camera/robot`, `camera/top_down`: rr.Image
* `plan`: markdown rr.TextDocument; `log`: rr.TextLog per action
* `scene_graph`: rr.GraphNodes + rr.GraphEdges
* `metrics/subgoals_done`, `metrics/completion` (and any extra): rr.Scalars

Timelines: `action` (sequence: 0 before the first action, then the action index) and
`sim_time` (a duration in simulated seconds). They start at 0; `set_step` (or
`log_action`, which sets them from its arguments) moves them on.

Nothing here decides anything: the recorder reads the world, robot and graph and logs.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from viz import blueprint as paths
from viz.camera import ROBOT_SIZE, TOP_DOWN_SIZE, robot_image, top_down_image
from viz.scene import (
    BoxesView,
    actor_held,
    door_view,
    furniture_views,
    object_views,
    person_views,
    robot_view,
    room_outlines,
    wall_boxes,
)
from viz.style import (
    ARM_RGBA,
    CATEGORY_RGBA,
    PATH_RGBA,
    PERSON_RGBA,
    ROBOT_RGBA,
    ROOM_RGBA,
    WALLS_RGBA,
    door_rgba,
    entity_label,
    state_rgba,
    to_rgba8,
)
from viz.text import action_level, action_line, plan_markdown

if TYPE_CHECKING:
    from scenes.geometry import HouseLayout
    from scenes.graph import SceneGraph
    from scenes.world import World
    from skills.robot import Robot

APPLICATION_ID = "tgpo_embodied"
ACTION_TIMELINE = "action"
SIM_TIME_TIMELINE = "sim_time"
PATH_Z = 0.03
VIEWER_PORT = 9876


def _rerun_executable() -> str | None:
    """The `rerun` CLI: on PATH, or next to the running interpreter (a venv's bin/)."""
    found = shutil.which("rerun")
    if found:
        return found
    candidate = Path(sys.executable).with_name("rerun.exe" if os.name == "nt" else "rerun")
    return str(candidate) if candidate.exists() else None


def _display_available() -> bool:
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class EpisodeRecorder:
    """Writes one episode to `path` (an .rrd file); see the module docstring for paths and timelines.

    `spawn=True` also opens a viewer (streaming to it as well as to the file) where that is
    possible; a failure to open one never raises, it is reported in `notes` and `viewer`
    stays False. `blueprint=False` leaves the viewer's layout to its heuristics.
    """

    def __init__(self, path: str | os.PathLike[str], *, spawn: bool = False, application_id: str = APPLICATION_ID,
                 recording_id: str | None = None, blueprint: bool = True, port: int = VIEWER_PORT):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.notes: list[str] = []
        self.viewer = False
        self.camera_ms: dict[str, float] = {}      # the last render time of each camera, in milliseconds
        self._closed = False
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        bp = paths.episode_blueprint() if blueprint else None
        if spawn:
            self.viewer = self._spawn(port, bp)
        if not self.viewer:
            self.rec.save(self.path, default_blueprint=bp)
        self.set_step(0, 0.0)

    def _spawn(self, port: int, bp: Any) -> bool:
        try:
            if not _display_available():
                raise RuntimeError("no display (DISPLAY / WAYLAND_DISPLAY unset)")
            exe = _rerun_executable()
            if exe is None:
                raise RuntimeError("no rerun executable on PATH or next to the interpreter")
            rr.spawn(port=port, connect=False, executable_path=exe)
            self.rec.set_sinks(rr.FileSink(str(self.path)), rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"),
                               default_blueprint=bp)
        except Exception as err:  # a viewer is a convenience: never fail the episode over it
            self.notes.append(f"viewer not opened, recording to {self.path} only: {err}")
            return False
        return True

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Flush everything and finish the file (footer included); safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self.rec.flush()
        self.rec.disconnect()

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------ time
    def set_step(self, action: int, sim_time: float | None = None) -> None:
        """Set the `action` timeline (sequence) and, when given, `sim_time` (simulated seconds) for what follows."""
        self.rec.set_time(ACTION_TIMELINE, sequence=int(action))
        if sim_time is not None:
            self.rec.set_time(SIM_TIME_TIMELINE, duration=float(sim_time))

    # ------------------------------------------------------------------ the house
    def log_house(self, world: World, layout: HouseLayout | None = None) -> None:
        """Rooms (outlines with names) and walls as static data, then furniture, objects and persons (`log_state`).

        `layout` defaults to the one the world was built from.
        """
        layout = layout if layout is not None else world.layout
        for name, strip in room_outlines(layout):
            self.rec.log(f"{paths.ROOMS}/{name}", rr.LineStrips3D([strip], colors=[to_rgba8(ROOM_RGBA)], radii=0.02,
                                                                  labels=[name], show_labels=True), static=True)
        centres, halves = wall_boxes(layout)
        if centres:
            self.rec.log(paths.WALLS, rr.Boxes3D(centers=centres, half_sizes=halves, colors=to_rgba8(WALLS_RGBA),
                                                 fill_mode="solid"), static=True)
        self.log_state(world)

    def log_state(self, world: World, *, held: str | None = None, names: Iterable[str] | None = None) -> None:
        """Poses, colours and labels of furniture (with doors), objects and persons as they are now.

        `held` marks the held object (default: the world's first agent record's `holding`);
        `names` limits the update to those entities (default: all).
        """
        if held is None and world.agents:
            held = next(iter(actor_held(world.agents[0])), None)
        wanted = set(names) if names is not None else None
        for view in furniture_views(world, wanted):
            self._log_boxes(f"{paths.FURNITURE}/{view.name}", view)
            door = door_view(world, view.name)
            if door is not None:
                self._log_boxes(f"{paths.FURNITURE}/{door.name}", door, label=False, door=True)
        for view in object_views(world, held, wanted):
            self._log_boxes(f"{paths.OBJECTS}/{view.name}", view)
        for view in person_views(world):
            if wanted is None or view.name in wanted:
                self.rec.log(f"{paths.PERSONS}/{view.name}",
                             rr.Boxes3D(centers=view.centers, half_sizes=view.half_sizes,
                                        colors=to_rgba8(PERSON_RGBA), labels=[view.name], fill_mode="solid"))

    def _log_boxes(self, entity: str, view: BoxesView, label: bool = True, door: bool = False) -> None:
        rgba = door_rgba(view.type, view.states) if door else state_rgba(view.category, view.type, view.states,
                                                                         view.held)
        colour = to_rgba8(rgba)
        text = entity_label(view.name, view.states, view.held)
        self.rec.log(entity, rr.Boxes3D(centers=view.centers, half_sizes=view.half_sizes,
                                        quaternions=[rr.Quaternion(xyzw=q) for q in view.quaternions],
                                        colors=colour, fill_mode="solid", labels=[text] if label else None))

    # ------------------------------------------------------------------ the robot and its path
    def log_robot(self, robot: Robot) -> None:
        """Base pose (Transform3D with a cylinder), the arm's link chain and joints, end effector and held object."""
        view = robot_view(robot)
        half = view.base_height / 2
        self.rec.log(f"{paths.ROBOT}/base",
                     rr.Transform3D(translation=(view.x, view.y, half),
                                    quaternion=rr.Quaternion(xyzw=(0.0, 0.0, float(np.sin(view.yaw / 2)),
                                                                   float(np.cos(view.yaw / 2))))),
                     rr.Cylinders3D(lengths=[view.base_height], radii=[view.base_radius], centers=[(0.0, 0.0, 0.0)],
                                    colors=to_rgba8(ROBOT_RGBA), fill_mode="solid", labels=["robot"]))
        self.rec.log(f"{paths.ROBOT}/base/heading",
                     rr.Arrows3D(origins=[(0.0, 0.0, half)], vectors=[(view.base_radius + 0.2, 0.0, 0.0)],
                                 colors=to_rgba8(ARM_RGBA)))
        self.rec.log(f"{paths.ROBOT}/arm", rr.LineStrips3D([view.arm_chain], colors=to_rgba8(ARM_RGBA), radii=0.02))
        self.rec.log(f"{paths.ROBOT}/joints", rr.Points3D(view.arm_chain, colors=to_rgba8(ARM_RGBA), radii=0.03))
        ee_label = f"holding {view.held}" if view.held else "hand empty"
        self.rec.log(f"{paths.ROBOT}/ee", rr.Points3D([view.ee, *view.fingers], radii=[0.035, 0.015, 0.015],
                                                      colors=to_rgba8(ROBOT_RGBA), labels=[ee_label, "", ""]))

    def log_path(self, path: Sequence[Sequence[float]] | None, *, label: str | None = None) -> None:
        """A planned base path (x, y points, e.g. `NavResult.path`) as a strip on the floor; empty/None clears it."""
        if not path:
            self.rec.log(paths.PATH, rr.Clear(recursive=False))
            return
        strip = [(float(pt[0]), float(pt[1]), PATH_Z) for pt in path]
        self.rec.log(paths.PATH, rr.LineStrips3D([strip], colors=to_rgba8(PATH_RGBA), radii=0.03,
                                                 labels=[label] if label else None))

    # ------------------------------------------------------------------ cameras
    def log_cameras(self, world: World, robot: Robot | None, *, robot_size: tuple[int, int] = ROBOT_SIZE,
                    top_down_size: tuple[int, int] = TOP_DOWN_SIZE, region: str | Sequence[float] = "house",
                    mount: str = "head") -> dict[str, np.ndarray]:
        """Render and log `camera/robot` (skipped without a robot) and `camera/top_down`; returns the images.

        `region` and `mount` are passed to viz.camera (`top_down_image`, `robot_image`);
        the render times go to `camera_ms`.
        """
        images: dict[str, np.ndarray] = {}
        if robot is not None:
            t0 = time.perf_counter()
            images["robot"] = robot_image(robot, robot_size, mount)
            self.camera_ms["robot"] = (time.perf_counter() - t0) * 1000
            self.rec.log(paths.CAMERA_ROBOT, rr.Image(images["robot"], color_model="RGB"))
        t0 = time.perf_counter()
        images["top_down"] = top_down_image(world, top_down_size, robot=robot, region=region)
        self.camera_ms["top_down"] = (time.perf_counter() - t0) * 1000
        self.rec.log(paths.CAMERA_TOP_DOWN, rr.Image(images["top_down"], color_model="RGB"))
        return images

    # ------------------------------------------------------------------ text
    def log_instruction_and_plan(self, instruction: str, trace: str | Iterable[Any] | None = None,
                                 subgoals: Iterable[Any] | None = None, plan: Iterable[Any] | None = None,
                                 *, title: str | None = None) -> str:
        """The instruction, decomposition trace, subgoals and PDDL plan as a markdown document at `plan`.

        Log it again after a replan (at the current step) to show the new plan. Returns the markdown.
        """
        text = plan_markdown(instruction, trace, subgoals, plan, title)
        self.rec.log(paths.PLAN, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
        return text

    def log_action(self, index: int, action: Any, ok: bool, reason: str = "", check_ok: bool = True,
                   missing: Sequence[Any] = (), unexpected: Sequence[Any] = (), sim_time: float | None = None) -> str:
        """One `log` line for an executed action, at timeline `action` = `index` (and `sim_time` when given).

        Level INFO when the skill and its transition check passed, WARN when only the check
        failed, ERROR when the skill failed. Returns the line.
        """
        self.set_step(index, sim_time)
        line = action_line(index, action, ok, reason, check_ok, missing, unexpected, sim_time)
        self.rec.log(paths.LOG, rr.TextLog(line, level=action_level(ok, check_ok)))
        return line

    def log_record(self, index: int, record: Any, sim_time: float | None = None) -> str:
        """`log_action` from a `skills.executor.ActionRecord` (`sim_time` default: the record's own)."""
        t = record.sim_time_s if sim_time is None else sim_time
        return self.log_action(index, record.action, record.ok, record.reason, record.check_ok, record.missing,
                               record.unexpected, t)

    def log_text(self, text: str, level: str = "INFO") -> None:
        """A free-form `log` line (replanning, episode outcome, ...)."""
        self.rec.log(paths.LOG, rr.TextLog(text, level=level))

    # ------------------------------------------------------------------ graph and metrics
    def log_scene_graph(self, graph: SceneGraph) -> None:
        """The scene graph at `scene_graph`: a node per room/furniture/object/agent/person, edges parent -> child
        for in/on links, actor -> location and actor -> held object. Edge kinds are not drawn (Rerun's graph
        edges have no labels); the node labels carry names and showing states."""
        ids: list[str] = []
        labels: list[str] = []
        colours: list[tuple[int, int, int, int]] = []
        for category, entity in graph.iter_entities():
            if entity.name in ids:
                continue
            ids.append(entity.name)
            states = getattr(entity, "states", None) or {}
            labels.append(entity_label(entity.name, states))
            colours.append(to_rgba8(CATEGORY_RGBA.get(category, (0.6, 0.6, 0.6, 1.0))))
        known = set(ids)
        edges: list[tuple[str, str]] = []
        for link in graph.links:
            if link.parent in known and link.child in known:
                edges.append((link.parent, link.child))
        for actor in (*graph.agents, *graph.persons):
            if actor.location in known:
                edges.append((actor.name, actor.location))
            edges += [(actor.name, obj) for obj in actor_held(actor) if obj in known]
        self.rec.log(paths.SCENE_GRAPH, rr.GraphNodes(ids, labels=labels, colors=colours, show_labels=True),
                     rr.GraphEdges(edges, graph_type="directed"))

    def log_scalars(self, subgoals_done: float, completion: float, **extra: float) -> None:
        """`metrics/subgoals_done`, `metrics/completion` and `metrics/<name>` for each extra value."""
        values = {"subgoals_done": subgoals_done, "completion": completion, **extra}
        for name, value in values.items():
            self.rec.log(f"{paths.METRICS}/{name}", rr.Scalars(float(value)))


__all__ = ["ACTION_TIMELINE", "SIM_TIME_TIMELINE", "EpisodeRecorder"]
