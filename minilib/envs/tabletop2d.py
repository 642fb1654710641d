"""The tabletop of paper section 5.3 as fast top-down 2D physics (pymunk), drawn with OpenCV.

The table plane has no gravity; friction against the table is pymunk's top-down idiom, a pivot and a
gear joint to the static body whose forces are capped at mu * m * g, so a pushed object stops soon after
the pusher does. The pusher and the fingers are kinematic bodies that move over fixed substeps and that
nothing can stop; a collision callback records which objects they touch, and a second one lets an
object they press on ride over the low rim. The height channel draws each object's height from the
shape table. See `minilib.envs.tabletop` for the shared rules.
"""

from __future__ import annotations

import cv2
import numpy as np
import pymunk

from minilib.envs.tabletop import (
    BORDER,
    BORDER_RGB,
    FINGER_HALF,
    GRASP_WIDTH,
    PUSH_DISTANCE,
    PUSHER_RADIUS,
    TABLE_RGB,
    WALL_HEIGHT,
    ObjectShape,
    TabletopEnv,
    height_level,
    rectangle,
)

DT, PUSH_SUBSTEPS, GRASP_SUBSTEPS, SETTLE_SUBSTEPS = 1 / 60, 24, 16, 6
FRICTION_MU, GRAVITY, DENSITY = 0.5, 10.0, 1.0  # table friction; objects' mass is density * area
CONTACT_FRICTION = 0.5  # between objects, and between an object and the end-effector
EFFECTOR, OBJECT, RIM = 1, 2, 3  # collision types
PARKED = (-10.0, -10.0)  # where the end-effector waits, far off the table
SHIFT = 4  # fractional bits of cv2's sub-pixel polygon coordinates


class Tabletop2D(TabletopEnv):
    """Push and grasp convex prisms on a table: pymunk physics, OpenCV rasterisation (see TabletopEnv)."""

    def __init__(self, **settings):
        """`settings`: those of TabletopEnv (size, rotations, objects, steps, camera, render mode)."""
        super().__init__(**settings)
        self.background = np.zeros((self.size, self.size), np.int32)  # label image: 0 table, 1 border, 2 + i object i
        rim = round(BORDER * self.size)  # pixels whose centre lies on the border
        self.background[:rim], self.background[-rim:], self.background[:, :rim], self.background[:, -rim:] = 1, 1, 1, 1
        self.space: pymunk.Space | None = None
        self.bodies: list[pymunk.Body] = []

    def _build(self, shapes: list[ObjectShape], poses: np.ndarray) -> None:
        self.space = space = pymunk.Space()
        lo, hi = BORDER / 2, 1 - BORDER / 2  # the walls' centre lines
        corners = [(lo, lo), (hi, lo), (hi, hi), (lo, hi)]
        rim = [pymunk.Segment(space.static_body, a, b, BORDER / 2) for a, b in zip(corners, corners[1:] + corners[:1])]
        for segment in rim:
            segment.collision_type = RIM
        space.add(*rim)
        self.bodies, self.object_of = [], {}
        for i, (shape, pose) in enumerate(zip(shapes, poses)):
            mass = DENSITY * pymunk.area_for_poly(shape.vertices)
            body = pymunk.Body(mass, pymunk.moment_for_poly(mass, shape.vertices))
            poly = pymunk.Poly(body, shape.vertices)
            poly.friction, poly.collision_type = CONTACT_FRICTION, OBJECT
            pivot = pymunk.PivotJoint(space.static_body, body, (0, 0), (0, 0))
            gear = pymunk.GearJoint(space.static_body, body, 0.0, 1.0)
            pivot.max_bias = gear.max_bias = 0.0
            pivot.max_force, gear.max_force = FRICTION_MU * mass * GRAVITY, FRICTION_MU * mass * GRAVITY * shape.radius
            space.add(body, poly, pivot, gear)
            self.bodies.append(body)
            self.object_of[poly] = i
            self._set_pose(i, pose)
        self.pusher = self._effector(pymunk.Circle(None, PUSHER_RADIUS))
        box = rectangle(2 * FINGER_HALF[0], 2 * FINGER_HALF[1])
        self.fingers = [self._effector(pymunk.Poly(None, box)) for _ in range(2)]
        self.contacts: set[tuple[pymunk.Body, int]] = set()  # (effector body, object) touching now
        self.touched: set[int] = set()
        space.on_collision(EFFECTOR, OBJECT, begin=self._begin_contact, separate=self._end_contact)
        space.on_collision(OBJECT, RIM, pre_solve=self._over_the_rim)
        self.palette = np.array(  # label -> (R, G, B, height level)
            [(*TABLE_RGB, 0), (*BORDER_RGB, height_level(WALL_HEIGHT))] + [(*s.rgb, height_level(s.height)) for s in shapes],
            dtype=np.uint8,
        )

    def _effector(self, shape: pymunk.Shape) -> pymunk.Body:
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        shape.body, shape.collision_type, shape.friction = body, EFFECTOR, CONTACT_FRICTION
        body.position = PARKED
        self.space.add(body, shape)
        return body

    def _begin_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        effector, obj = arbiter.shapes
        self.contacts.add((effector.body, self.object_of[obj]))
        self.touched.add(self.object_of[obj])

    def _end_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        effector, obj = arbiter.shapes
        self.contacts.discard((effector.body, self.object_of[obj]))

    def _over_the_rim(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        """The rim is low: it stops an object that slides into it, but one the end-effector presses rides over."""
        obj = self.object_of[arbiter.shapes[0]]
        arbiter.process_collision = not any(i == obj for _, i in self.contacts)

    def poses(self) -> np.ndarray:
        return np.array([(b.position.x, b.position.y, b.angle) for b in self.bodies]).reshape(-1, 3)

    def _set_pose(self, index: int, pose: np.ndarray) -> None:
        body = self.bodies[index]
        body.position, body.angle = (float(pose[0]), float(pose[1])), float(pose[2])
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        self.space.reindex_shapes_for_body(body)

    def _move(self, body: pymunk.Body, position: np.ndarray, angle: float, velocity: np.ndarray) -> None:
        body.position, body.angle, body.velocity = tuple(position), angle, tuple(velocity)
        self.space.reindex_shapes_for_body(body)

    def _push(self, start: np.ndarray, direction: np.ndarray) -> set[int]:
        self.touched.clear()
        self._move(self.pusher, start, 0.0, direction * PUSH_DISTANCE / (PUSH_SUBSTEPS * DT))
        for _ in range(PUSH_SUBSTEPS):
            self.space.step(DT)
        self._settle()
        return set(self.touched)

    def _grasp(self, centre: np.ndarray, direction: np.ndarray) -> tuple[set[int], int | None]:
        self.touched.clear()
        angle = float(np.arctan2(direction[1], direction[0]))
        speed = (GRASP_WIDTH / 2 - FINGER_HALF[0]) / (GRASP_SUBSTEPS * DT)
        for finger, side in zip(self.fingers, (-1, 1)):
            self._move(finger, centre + side * GRASP_WIDTH / 2 * direction, angle, -side * speed * direction)
        caught = None
        for _ in range(GRASP_SUBSTEPS):
            self.space.step(DT)
            first, second = ({i for body, i in self.contacts if body is finger} for finger in self.fingers)
            held = first & second
            if held:
                caught = min(held)
                self.bodies[caught].velocity, self.bodies[caught].angular_velocity = (0.0, 0.0), 0.0
                break
        self._settle()
        return set(self.touched), caught

    def _settle(self) -> None:
        """Lift the end-effector away, let the objects slide to a stop, and leave them at rest."""
        for body in (self.pusher, *self.fingers):
            self._move(body, np.array(PARKED), 0.0, np.zeros(2))
        for _ in range(SETTLE_SUBSTEPS):
            self.space.step(DT)
        for body in self.bodies:
            body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        self.contacts.clear()

    def _observation(self) -> np.ndarray:
        labels = self.background.copy()
        for i, polygon in enumerate(self.polygons()):
            points = np.round((polygon * self.size - 0.5) * (1 << SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(labels, points, 2 + i, lineType=cv2.LINE_8, shift=SHIFT)
        return np.ascontiguousarray(self.palette[labels].transpose(2, 0, 1))
