"""The robot's channels for Foxglove: every stage turned into messages of
Foxglove's well-known schemas (poses, frame transforms, scenes) where one
fits, and JSON with a JSON schema for the rest (the stage itself, the marks,
the lambdas). :class:`FoxgloveSink` logs them on a Foxglove SDK
:class:`foxglove.Context`, to which a WebSocket server (live) or an MCAP
writer (the export) is attached: both get the same channels, so one layout
(docs/foxglove-layout.json) opens either.

Channels (topics), units converted to Foxglove's metres and radians:

- ``/tf`` (foxglove.FrameTransforms): ``odom`` -> ``robot``, the pose from the
  wheel counters' odometry (:mod:`khepera.viz.odometry`); with a simulated
  world also ``arena`` -> ``odom`` (the true pose at the first stage, so the
  odometry starts where the robot is) and ``arena`` -> ``robot_truth``;
- ``/khepera/pose`` (foxglove.PoseInFrame, frame ``odom``): the odometry pose;
- ``/khepera/pose_truth`` (foxglove.PoseInFrame, frame ``arena``): the
  simulator's ground truth;
- ``/khepera/ir`` (foxglove.SceneUpdate, frame ``robot``): the body and the
  eight IR readings as rays from each sensor along its axis, as long as the
  distance the reading means on white paper (the manual's response curve),
  red for a high reading;
- ``/khepera/arena`` (foxglove.SceneUpdate, frame ``arena``; simulated world
  only): walls, cylinders, the person's hands and the true body;
- ``/khepera/stage``, ``/khepera/marks``, ``/khepera/lambdas`` (JSON, schemas
  in :mod:`khepera.viz.json_schemas`).

Time stamps: ``epoch_ns`` (nanoseconds since the Unix epoch at stage time 0)
plus the stage time t. Nothing is built for a channel no sink subscribed to,
so an idle server costs the loop one check per channel.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Protocol

from khepera.body import BODY_DIAMETER_MM, BODY_HEIGHT_MM, IR_SENSOR_POSES
from khepera.recording_format import stage_to_dict
from khepera.stage import Stage
from khepera.viz.json_schemas import LAMBDAS_SCHEMA, MARKS_SCHEMA, STAGE_SCHEMA
from khepera.viz.odometry import Odometry, OdometryPose
from khepera.viz.topics import (
    ARENA_FRAME,
    ARENA_TOPIC,
    IR_TOPIC,
    LAMBDAS_TOPIC,
    MARKS_TOPIC,
    ODOM_FRAME,
    POSE_TOPIC,
    ROBOT_FRAME,
    STAGE_TOPIC,
    TF_TOPIC,
    TRUTH_FRAME,
    TRUTH_TOPIC,
)

import foxglove
from foxglove import channels as fc
from foxglove import messages as fm

#: IR sensor poses on the Khepera II: x forward, y left (mm), direction
#: (degrees), the robot's published ones (:mod:`khepera.body`).
IR_SENSORS = IR_SENSOR_POSES
#: The IR response on white paper, (reading, distance mm), the manual's
#: section 3.1.8 as RoadNarrows' default calibration has it: for drawing only.
IR_RESPONSE = ((1000, 10.0), (450, 20.0), (275, 30.0), (190, 40.0), (150, 50.0), (125, 60.0),
               (100, 80.0), (80, 100.0))  # fmt: skip
_MM = 0.001  # metres per mm


class _Pose(Protocol):
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def theta(self) -> float: ...


class _Wall(Protocol):
    @property
    def x1(self) -> float: ...
    @property
    def y1(self) -> float: ...
    @property
    def x2(self) -> float: ...
    @property
    def y2(self) -> float: ...


class _Cylinder(Protocol):
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def radius(self) -> float: ...
    @property
    def carried(self) -> bool: ...


class GroundTruth(Protocol):
    """What the view draws of a simulated world (:class:`fakes.world.World`):
    mm and rad, x right, y up, heading counter-clockwise from +x."""

    @property
    def pose(self) -> _Pose: ...
    @property
    def walls(self) -> Iterable[_Wall]: ...
    @property
    def cylinders(self) -> Iterable[_Cylinder]: ...


def ir_distance_mm(reading: int) -> float:
    """The distance a reading means on white paper (``IR_RESPONSE``, linear
    between its points, clamped to its ends), mm."""
    if reading >= IR_RESPONSE[0][0]:
        return IR_RESPONSE[0][1]
    for (high, near), (low, far) in zip(IR_RESPONSE, IR_RESPONSE[1:]):
        if reading >= low:
            return far + (near - far) * (reading - low) / (high - low)
    return IR_RESPONSE[-1][1]


def _stamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=ns // 10**9, nsec=ns % 10**9)


def _position(x_mm: float, y_mm: float) -> fm.Vector3:
    return fm.Vector3(x=x_mm * _MM, y=y_mm * _MM, z=0.0)


def _rotation(heading: float) -> fm.Quaternion:
    """The rotation by ``heading`` rad about the vertical axis."""
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2))


def _pose(x_mm: float, y_mm: float, heading: float) -> fm.Pose:
    return fm.Pose(position=_position(x_mm, y_mm), orientation=_rotation(heading))


def _transform(
    ns: int, parent: str, child: str, x_mm: float, y_mm: float, heading: float
) -> fm.FrameTransform:
    return fm.FrameTransform(
        timestamp=_stamp(ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=_position(x_mm, y_mm),
        rotation=_rotation(heading),
    )


def _color(r: float, g: float, b: float, a: float = 1.0) -> fm.Color:
    return fm.Color(r=r, g=g, b=b, a=a)


def _disc(
    x_mm: float, y_mm: float, diameter_mm: float, height_mm: float, color: fm.Color
) -> fm.CylinderPrimitive:
    return fm.CylinderPrimitive(
        pose=fm.Pose(
            position=fm.Vector3(x=x_mm * _MM, y=y_mm * _MM, z=height_mm * _MM / 2),
            orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
        ),
        size=fm.Vector3(x=diameter_mm * _MM, y=diameter_mm * _MM, z=height_mm * _MM),
        bottom_scale=1.0, top_scale=1.0, color=color,
    )  # fmt: skip


_RAY_Z = 0.02  # m above the floor, over the grid
#: Each sensor's origin (m) and unit direction in the robot's frame.
_SENSOR_AXES = tuple(
    (x * _MM, y * _MM, math.cos(math.radians(deg)), math.sin(math.radians(deg)))
    for x, y, deg in IR_SENSORS
)
_SENSOR_ORIGINS = tuple(fm.Point3(x=x, y=y, z=_RAY_Z) for x, y, _, _ in _SENSOR_AXES)
#: Ray colours from green (0) to red (1023), in 33 steps: made once, not per stage.
_RAY_COLORS = tuple(_color(i / 32, 1.0 - i / 32, 0.1) for i in range(33))
_BODY = _disc(0.0, 0.0, BODY_DIAMETER_MM, BODY_HEIGHT_MM, _color(0.2, 0.4, 0.9, 0.8))
_TRUE_BODY = _disc(0.0, 0.0, BODY_DIAMETER_MM, BODY_HEIGHT_MM, _color(0.1, 0.7, 0.2, 0.5))


def ir_entity(ns: int, proximity: Iterable[int]) -> fm.SceneEntity:
    """The body and the eight IR rays (one line list: each ray from its
    sensor along its axis, as long as ``ir_distance_mm``), in the robot's frame."""
    points, colors = [], []
    for (x, y, dx, dy), origin, reading in zip(_SENSOR_AXES, _SENSOR_ORIGINS, proximity):
        length = ir_distance_mm(reading) * _MM
        points += [origin, fm.Point3(x=x + length * dx, y=y + length * dy, z=_RAY_Z)]
        color = _RAY_COLORS[round(max(0, min(1023, reading)) / 1023 * 32)]
        colors += [color, color]
    rays = fm.LinePrimitive(
        type=fm.LinePrimitiveLineType.LineList, thickness=2.0, scale_invariant=True,
        points=points, colors=colors,
    )  # fmt: skip
    return fm.SceneEntity(
        timestamp=_stamp(ns), frame_id=ROBOT_FRAME, id="ir", lines=[rays], cylinders=[_BODY]
    )


def walls_primitive(world: GroundTruth) -> fm.LinePrimitive:
    """The arena's walls as one line list (they never move: build it once)."""
    points = []
    for wall in world.walls:
        points += [fm.Point3(x=wall.x1 * _MM, y=wall.y1 * _MM, z=0.0),
                   fm.Point3(x=wall.x2 * _MM, y=wall.y2 * _MM, z=0.0)]  # fmt: skip
    return fm.LinePrimitive(
        type=fm.LinePrimitiveLineType.LineList, thickness=0.004, points=points,
        color=_color(0.1, 0.1, 0.1),
    )  # fmt: skip


def arena_entities(
    ns: int, world: GroundTruth, walls: fm.LinePrimitive | None = None
) -> list[fm.SceneEntity]:
    """Walls (``walls``, else built), cylinders, the person's hands (if
    any) and the true body."""
    things = [
        _disc(c.x, c.y, 2 * c.radius, 40.0,
              _color(1.0, 0.55, 0.0) if c.carried else _color(0.6, 0.6, 0.6))
        for c in world.cylinders
    ]  # fmt: skip
    hands = getattr(world, "hand_bodies", ())
    things += [_disc(x, y, 2 * r, 20.0, _color(0.95, 0.75, 0.6, 0.7)) for x, y, r in hands]
    stamp = _stamp(ns)
    walls = walls if walls is not None else walls_primitive(world)
    return [
        fm.SceneEntity(timestamp=stamp, frame_id=ARENA_FRAME, id="walls", lines=[walls]),
        fm.SceneEntity(timestamp=stamp, frame_id=ARENA_FRAME, id="cylinders", cylinders=things),
        fm.SceneEntity(timestamp=stamp, frame_id=TRUTH_FRAME, id="body", cylinders=[_TRUE_BODY]),
    ]


def _json_channel(
    topic: str, schema: Mapping[str, Any], context: foxglove.Context
) -> foxglove.Channel:
    return foxglove.Channel(
        topic,
        schema=foxglove.Schema(
            name=str(schema["title"]), encoding="jsonschema", data=json.dumps(schema).encode()
        ),
        message_encoding="json",
        context=context,
    )


class FoxgloveSink:
    """A stage sink that logs every stage's messages on ``context``.

    ``skills``: the model's skills in order (for the lambdas channel);
    ``world``: the simulated world's ground truth, or a callable giving it
    (None on a robot); ``extras``: a callable giving more fields of the
    lambdas message (``gate``, ``driving``, ``methods``); ``epoch_ns``:
    nanoseconds since the epoch at stage time 0. ``on_close`` runs once at
    :meth:`close` (the owner stops its server or writer there).
    """

    name = "the Foxglove view"
    #: What to open in Foxglove, for a live view (:func:`khepera.viz.live.start_live_view`).
    url = ""

    def __init__(
        self,
        context: foxglove.Context,
        *,
        skills: Iterable[str] = (),
        world: GroundTruth | Callable[[], GroundTruth | None] | None = None,
        extras: Callable[[], Mapping[str, Any]] | None = None,
        epoch_ns: int = 0,
        on_close: Callable[[], None] | None = None,
    ) -> None:
        # Held: the SDK closes a context's channels when the context is collected.
        self.context = context
        self.skills = list(skills)
        self._world = world
        self.extras = extras
        self.epoch_ns = epoch_ns
        self._on_close = on_close
        self.odometry = Odometry()
        self.mark_changes = 0
        self._marks: frozenset[str] | None = None
        self._odom_origin: tuple[float, float, float] | None = None
        self._walls: tuple[object, fm.LinePrimitive] | None = None  # (the walls, drawn)
        self.tf = fc.FrameTransformsChannel(TF_TOPIC, context=context)
        self.pose = fc.PoseInFrameChannel(POSE_TOPIC, context=context)
        self.truth = fc.PoseInFrameChannel(TRUTH_TOPIC, context=context)
        self.ir = fc.SceneUpdateChannel(IR_TOPIC, context=context)
        self.arena = fc.SceneUpdateChannel(ARENA_TOPIC, context=context)
        self.stage = _json_channel(STAGE_TOPIC, STAGE_SCHEMA, context)
        self.marks = _json_channel(MARKS_TOPIC, MARKS_SCHEMA, context)
        self.lambdas = _json_channel(LAMBDAS_TOPIC, LAMBDAS_SCHEMA, context)

    def world(self) -> GroundTruth | None:
        world = self._world
        return world() if callable(world) else world

    def on_stage(self, stage: Stage) -> None:
        ns = self.epoch_ns + round(stage.t * 1e9)
        pose = self.odometry.update(stage.position, stage.t) if stage.position else None
        # The world is read (and, on the simulator, brought up to now) only
        # for someone who looks, and once where the odometry starts.
        wanted = self.tf.has_sinks() or self.truth.has_sinks() or self.arena.has_sinks()
        world = self.world() if wanted or (pose and self._odom_origin is None) else None
        self._log_frames(ns, pose, world)
        if self.stage.has_sinks():
            self.stage.log(stage_to_dict(stage), log_time=ns)
        if self._marks is None or stage.marks != self._marks:
            self._log_marks(ns, stage)
        if self.ir.has_sinks():
            self.ir.log(fm.SceneUpdate(entities=[ir_entity(ns, stage.proximity)]), log_time=ns)
        if world is not None and self.arena.has_sinks():
            if self._walls is None or self._walls[0] is not world.walls:
                self._walls = (world.walls, walls_primitive(world))
            entities = arena_entities(ns, world, self._walls[1])
            self.arena.log(fm.SceneUpdate(entities=entities), log_time=ns)
        extras = self.extras() if self.extras is not None else {}
        if (stage.lambdas is not None or extras) and self.lambdas.has_sinks():
            self.lambdas.log(self._lambdas_message(stage, extras), log_time=ns)

    def _log_frames(self, ns: int, pose: OdometryPose | None, world: GroundTruth | None) -> None:
        """The transforms and both poses; the poses (x, y, heading) in the
        frames they are in, built only for channels someone subscribed to."""
        true = world.pose if world is not None else None
        if true is not None and self._odom_origin is None and pose is not None:
            self._odom_origin = (true.x, true.y, true.theta)  # where the counting starts
        frames = []  # (parent, child, x, y, heading)
        if pose is not None:
            frames.append((ODOM_FRAME, ROBOT_FRAME, pose.x, pose.y, pose.heading))
            self._log_pose(self.pose, ns, ODOM_FRAME, pose.x, pose.y, pose.heading)
        if true is not None:
            if self._odom_origin is not None:
                frames.append((ARENA_FRAME, ODOM_FRAME, *self._odom_origin))
            frames.append((ARENA_FRAME, TRUTH_FRAME, true.x, true.y, true.theta))
            self._log_pose(self.truth, ns, ARENA_FRAME, true.x, true.y, true.theta)
        if frames and self.tf.has_sinks():
            transforms = [_transform(ns, *frame) for frame in frames]
            self.tf.log(fm.FrameTransforms(transforms=transforms), log_time=ns)

    @staticmethod
    def _log_pose(
        channel: fc.PoseInFrameChannel, ns: int, frame: str, x: float, y: float, heading: float
    ) -> None:
        if channel.has_sinks():
            message = fm.PoseInFrame(
                timestamp=_stamp(ns), frame_id=frame, pose=_pose(x, y, heading)
            )
            channel.log(message, log_time=ns)

    def _log_marks(self, ns: int, stage: Stage) -> None:
        before = self._marks or frozenset()
        self._marks = stage.marks
        self.marks.log(
            {
                "k": stage.k,
                "t": stage.t,
                "marks": sorted(stage.marks),
                "started": sorted(stage.marks - before),
                "ended": sorted(before - stage.marks),
            },
            log_time=ns,
        )
        self.mark_changes += 1

    def _lambdas_message(self, stage: Stage, extras: Mapping[str, Any]) -> dict[str, Any]:
        message: dict[str, Any] = {
            "k": stage.k,
            "t": stage.t,
            "skills": self.skills,
            "lambda": {s: float(v) for s, v in (stage.lambdas or {}).items()},
        }
        message.update(
            {key: extras[key] for key in ("methods", "gate", "driving") if key in extras}
        )
        if "driving" in message:
            driving = message["driving"]
            message["driving_index"] = self.skills.index(driving) if driving in self.skills else -1
        return message

    def close(self) -> None:
        on_close, self._on_close = self._on_close, None
        if on_close is not None:
            on_close()


__all__ = [
    "FoxgloveSink",
    "GroundTruth",
    "IR_RESPONSE",
    "IR_SENSORS",
    "arena_entities",
    "ir_distance_mm",
    "ir_entity",
    "walls_primitive",
]
