"""The geometric plan of a house: what the layout step produces and the PyBullet builder consumes.

Pure data, in metres, world frame: z up, the floor at z = 0. A `Box` is a cuboid given by
its centre, half extents and a yaw about z. The layout (scenes/layout.py) turns a scene
graph into a `HouseLayout`; the world builder (scenes/world.py) makes bodies from it; the
extractor reads the scene graph back from the physics state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Shape = Literal["box", "cylinder", "articulated"]

#: The layout's region for furniture that the graph puts in no room; never extracted as a room.
UNASSIGNED_ROOM = "__unassigned__"


@dataclass(frozen=True)
class Box:
    x: float
    y: float
    z: float
    hx: float
    hy: float
    hz: float
    yaw: float = 0.0

    @property
    def top(self) -> float:
        return self.z + self.hz

    @property
    def bottom(self) -> float:
        return self.z - self.hz


@dataclass(frozen=True)
class RoomPlan:
    """A room as an axis-aligned rectangle of floor."""

    name: str
    x0: float
    y0: float
    x1: float
    y1: float

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True)
class Doorway:
    """A gap of `width` in the wall shared by two adjacent rooms, centred at (x, y).

    `axis` is the direction the wall runs in ("x" or "y"); the robot passes across it.
    """

    room_a: str
    room_b: str
    x: float
    y: float
    width: float
    axis: Literal["x", "y"]


@dataclass(frozen=True)
class DoorPlan:
    """A revolute door on the front face of an articulated piece of furniture."""

    hinge_x: float
    hinge_y: float
    width: float
    height: float
    thickness: float
    closed_yaw: float        # world yaw of the door panel when closed
    open_angle: float        # radians the door turns to be open (sign gives the direction)


@dataclass(frozen=True)
class FurniturePlan:
    """A piece of furniture or a device: its body, the surface on top, and its interior if any."""

    name: str
    type: str
    room: str
    shape: Shape
    body: Box                              # outer envelope (for an articulated body: the carcass)
    support_z: float                       # height of the top surface that `on` children rest on
    cavity: Box | None = None              # interior volume that `in` children sit in
    door: DoorPlan | None = None           # articulated bodies only
    against_wall: bool = False


@dataclass(frozen=True)
class ObjectPlan:
    """An object at rest on (`on`) or inside (`in`) its parent (furniture or another object)."""

    name: str
    type: str
    parent: str
    relation: Literal["on", "in"]
    shape: Literal["box", "cylinder"]
    body: Box
    cavity: Box | None = None              # open-topped inside of a container with `in` children


@dataclass
class HouseLayout:
    """Everything the builder needs, plus what the layout had to stretch or default (the build report)."""

    rooms: list[RoomPlan]
    doorways: list[Doorway]
    walls: list[Box]
    furniture: dict[str, FurniturePlan]
    objects: dict[str, ObjectPlan]
    report: list[str] = field(default_factory=list)
    wall_height: float = 2.6
    wall_thickness: float = 0.1
