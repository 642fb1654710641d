"""The tabletop of paper section 5.3, shared by its 2D (pymunk) and 3D (MuJoCo) simulations.

A 1.0 x 1.0 table seen from above as an RGB-D image [4, size, size], with a low border, and a few
convex objects on it. The action (after Zeng et al. 2018, the paper's) is a primitive, push or grasp,
one of R orientations and a pixel, so that a policy's score maps [2R, size, size] flatten onto it.
The environment's reward is always 0: the exploration reward comes from the agent; `info["interaction"]`
reports whether the end-effector touched an object, the paper's metric.

Table frame: x to the right, y down (image rows), in table units; pixel (y, x) covers
[x/size, (x+1)/size] x [y/size, (y+1)/size]. Orientation r points along angle r * 2*pi / R, measured from
+x towards +y (clockwise on the image), for both primitives: a push moves that way, a grasp's fingers
close along that line (so r and r + R/2 are the same grasp). Height channel: one level is
`HEIGHT_PER_LEVEL` table units above the table surface (level 0), clipped at 255.

Rules of the primitives, the same in both simulations:
- the end-effector comes down at the pixel; if its footprint (the pusher's disc, either finger's box)
  lands on an object, that is an interaction and the object is knocked `KNOCK_DISTANCE` straight away
  from where the effector came down (unless that would overlap another object), so that every
  interaction shows in the image, as the paper's robot detects interactions by a change of its RGB-D image;
- else a push moves the pusher `PUSH_DISTANCE` along the orientation; a grasp closes the two fingers,
  `GRASP_WIDTH` apart, until their faces meet or both touch one object, which is then caught
  (`info["grasped"]`): held where the fingers centred it and set down again (the lift is not simulated);
- a primitive whose swept footprint clears every object's bounding circle cannot touch anything, so it
  is not simulated (objects are at rest between actions);
- the border is a low rim: it stops an object that slides into it, but one that the end-effector presses
  on rides over it; an object whose centre leaves the table is put back at a random free pose
  (`info["respawned"]`).
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

PRIMITIVES = ("push", "grasp")
PUSH, GRASP = 0, 1
MIN_SIZE, MAX_OBJECTS = 32, 6
BORDER, WALL_HEIGHT = 0.02, 0.015  # the low border: its width inside the table and its height
PUSHER_RADIUS, PUSH_DISTANCE = 0.025, 0.12
GRASP_WIDTH = 0.12  # distance between the finger centres when open
FINGER_HALF = (0.01, 0.025)  # a finger box's half thickness (along the closing line) and half width
HEIGHT_PER_LEVEL = 0.0005  # table units per level of the height channel: 0.08 tall -> level 160
TABLE_RGB, BORDER_RGB = (205, 195, 175), (110, 90, 70)
PLACEMENT_MARGIN = 0.03  # free space kept between objects, and between an object and the border
KNOCK_DISTANCE = 0.04  # how far an object slides when the end-effector comes down on it
CAMERA_STREAM = 1  # the camera's noise is drawn from the stream [seed, CAMERA_STREAM], apart from the tables' layouts


@dataclass(frozen=True)
class ObjectShape:
    """A rigid prism: convex footprint (vertices about its centroid, table units), colour, height."""

    name: str
    vertices: tuple[tuple[float, float], ...]
    rgb: tuple[int, int, int]
    height: float

    @property
    def radius(self) -> float:
        """Bounding-circle radius about the centroid."""
        return float(np.linalg.norm(np.array(self.vertices), axis=1).max())


def _centred(points: Sequence[tuple[float, float]]) -> tuple[tuple[float, float], ...]:
    """The polygon moved so that its area centroid is at the origin (the body's pose is its centroid)."""
    p = np.asarray(points, dtype=float)
    q = np.roll(p, -1, axis=0)
    cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    centroid = ((p + q) * cross[:, None]).sum(axis=0) / (3.0 * cross.sum())
    return tuple((round(float(x), 6), round(float(y), 6)) for x, y in p - centroid)


def regular(n: int, radius: float, phase: float = 0.0) -> tuple[tuple[float, float], ...]:
    """A regular n-gon of circumradius `radius`; a disc is a 12-gon."""
    angles = phase + 2 * np.pi * np.arange(n) / n
    return _centred(np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1))


def rectangle(width: float, depth: float) -> tuple[tuple[float, float], ...]:
    w, d = width / 2, depth / 2
    return _centred([(-w, -d), (w, -d), (w, d), (-w, d)])


def trapezoid(bottom: float, top: float, depth: float) -> tuple[tuple[float, float], ...]:
    return _centred([(-bottom / 2, 0), (bottom / 2, 0), (top / 2, depth), (-top / 2, depth)])


def rhombus(long: float, short: float) -> tuple[tuple[float, float], ...]:
    return _centred([(-long / 2, 0), (0, -short / 2), (long / 2, 0), (0, short / 2)])


def parallelogram(width: float, depth: float, skew: float) -> tuple[tuple[float, float], ...]:
    return _centred([(0, 0), (width, 0), (width + skew, depth), (skew, depth)])


TRAINING_OBJECTS = (
    ObjectShape("triangle", regular(3, 0.06, np.pi / 2), (220, 40, 40), 0.05),
    ObjectShape("square", rectangle(0.09, 0.09), (40, 120, 220), 0.04),
    ObjectShape("big_square", rectangle(0.13, 0.13), (30, 160, 90), 0.03),
    ObjectShape("block_2x1", rectangle(0.14, 0.07), (240, 160, 30), 0.05),
    ObjectShape("block_3x1", rectangle(0.16, 0.055), (150, 60, 200), 0.04),
    ObjectShape("long_bar", rectangle(0.20, 0.04), (20, 20, 20), 0.03),
    ObjectShape("pentagon", regular(5, 0.06, -np.pi / 2), (250, 110, 180), 0.05),
    ObjectShape("hexagon", regular(6, 0.065), (90, 200, 230), 0.04),
    ObjectShape("disc", regular(12, 0.05), (250, 230, 40), 0.06),
    ObjectShape("big_disc", regular(12, 0.075), (130, 80, 40), 0.03),
    ObjectShape("trapezoid", trapezoid(0.14, 0.08, 0.07), (0, 140, 140), 0.05),
    ObjectShape("rhombus", rhombus(0.14, 0.08), (200, 0, 90), 0.04),
    ObjectShape("right_triangle", _centred([(0, 0), (0.12, 0), (0, 0.08)]), (100, 100, 240), 0.05),
    ObjectShape("octagon", regular(8, 0.06, np.pi / 8), (160, 220, 60), 0.07),
    ObjectShape("tall_triangle", _centred([(-0.04, 0), (0.04, 0), (0, 0.14)]), (240, 90, 20), 0.04),
    ObjectShape("heptagon", regular(7, 0.06), (60, 60, 140), 0.05),
    ObjectShape("kite", _centred([(0, -0.05), (0.045, 0), (0, 0.1), (-0.045, 0)]), (180, 140, 220), 0.04),
    ObjectShape("parallelogram", parallelogram(0.11, 0.06, 0.04), (230, 200, 150), 0.05),
    ObjectShape("block_4x3", rectangle(0.12, 0.09), (70, 170, 170), 0.08),
    ObjectShape("wide_trapezoid", trapezoid(0.18, 0.10, 0.06), (170, 40, 40), 0.04),
)
HELD_OUT_OBJECTS = (
    ObjectShape("big_triangle", regular(3, 0.09, -np.pi / 2), (250, 140, 140), 0.04),
    ObjectShape("small_square", rectangle(0.075, 0.075), (0, 60, 160), 0.06),
    ObjectShape("plank", rectangle(0.18, 0.065), (200, 170, 0), 0.03),
    ObjectShape("thin_bar", rectangle(0.17, 0.035), (120, 120, 120), 0.05),
    ObjectShape("big_pentagon", regular(5, 0.08, np.pi / 2), (0, 200, 120), 0.04),
    ObjectShape("small_hexagon", regular(6, 0.045, np.pi / 6), (210, 60, 230), 0.07),
    ObjectShape("small_disc", regular(12, 0.04), (255, 120, 0), 0.05),
    ObjectShape("thin_rhombus", rhombus(0.17, 0.06), (100, 40, 120), 0.04),
    ObjectShape("tall_trapezoid", trapezoid(0.10, 0.05, 0.10), (40, 100, 60), 0.05),
    ObjectShape("decagon", regular(10, 0.065), (150, 190, 250), 0.06),
)
OBJECT_SETS = {"train": TRAINING_OBJECTS, "held_out": HELD_OUT_OBJECTS}


def shapes_of(name: str) -> tuple[ObjectShape, ...]:
    """The shapes of a named set: "train" (20) or "held_out" (10, never seen in training)."""
    if name not in OBJECT_SETS:
        raise ValueError(f"unknown object set {name!r}: choose one of {', '.join(OBJECT_SETS)}")
    return OBJECT_SETS[name]


def encode_action(primitive: int, rotation: int, y: int, x: int, rotations: int, size: int) -> int:
    """Flat index ((primitive * R + rotation) * H + y) * W + x: the C-order flatten of [2R, H, W] maps."""
    checks = (("primitive (0 push, 1 grasp)", primitive, len(PRIMITIVES)), ("rotation", rotation, rotations))
    for name, value, bound in (*checks, ("y", y, size), ("x", x, size)):
        if not 0 <= value < bound:
            raise ValueError(f"{name} must lie in [0, {bound - 1}], got {value}")
    return int(((primitive * rotations + rotation) * size + y) * size + x)


def decode_action(index: int, rotations: int, size: int) -> tuple[int, int, int, int]:
    """(primitive, rotation, y, x) of a flat action index; the inverse of `encode_action`."""
    n = len(PRIMITIVES) * rotations * size * size
    if not 0 <= index < n:
        raise ValueError(f"action index must lie in [0, {n - 1}] (Discrete({n})), got {index}")
    channel, y, x = np.unravel_index(int(index), (len(PRIMITIVES) * rotations, size, size))
    return int(channel // rotations), int(channel % rotations), int(y), int(x)


def pixel_to_table(y: int, x: int, size: int) -> np.ndarray:
    """The table point (x, y) at the centre of pixel (y, x)."""
    return (np.array([x, y], dtype=float) + 0.5) / size


def table_to_pixel(point: Sequence[float], size: int) -> tuple[int, int]:
    """The pixel (y, x) that holds table point (x, y)."""
    x, y = np.clip(np.floor(np.asarray(point, dtype=float) * size), 0, size - 1).astype(int)
    return int(y), int(x)


def place_polygon(vertices: Sequence[tuple[float, float]] | np.ndarray, pose: Sequence[float]) -> np.ndarray:
    """Vertices [k, 2] of a polygon turned by pose's angle and moved to its (x, y)."""
    x, y, angle = pose
    c, s = np.cos(angle), np.sin(angle)
    return np.asarray(vertices, dtype=float) @ np.array([[c, s], [-s, c]]) + (x, y)


def convex_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex polygons [k, 2] overlap (separating axis test)."""
    for polygon in (a, b):
        edges = np.roll(polygon, -1, axis=0) - polygon
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(axis=0) < pb.min(axis=0)) | (pb.max(axis=0) < pa.min(axis=0))):
            return False
    return True


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point [n, 2] to the segment a-b."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def effector_footprints(primitive: int, point: np.ndarray, angle: float) -> list[np.ndarray]:
    """Where the end-effector comes down: the pusher's disc (as a 12-gon) or the two open fingers' boxes."""
    if primitive == PUSH:
        return [place_polygon(regular(12, PUSHER_RADIUS), (*point, 0.0))]
    box = rectangle(2 * FINGER_HALF[0], 2 * FINGER_HALF[1])
    u = np.array([np.cos(angle), np.sin(angle)])
    return [place_polygon(box, (*(point + side * GRASP_WIDTH / 2 * u), angle)) for side in (-1, 1)]


def effector_sweep(primitive: int, point: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The segment and radius of a capsule that holds everything the end-effector sweeps."""
    u = np.array([np.cos(angle), np.sin(angle)])
    if primitive == PUSH:
        return point, point + PUSH_DISTANCE * u, PUSHER_RADIUS
    return point - GRASP_WIDTH / 2 * u, point + GRASP_WIDTH / 2 * u, float(np.hypot(*FINGER_HALF))


def height_level(height: float) -> int:
    """The height channel's level for a height above the table (table units)."""
    return int(min(255, round(height / HEIGHT_PER_LEVEL)))


class TabletopEnv(gym.Env):
    """Push and grasp objects on a table seen from above; what the two simulations share.

    A subclass simulates: `_build` puts the chosen shapes at their poses, `poses` reads them back,
    `_set_pose` moves one (at rest), `_push` and `_grasp` run a primitive and return which objects the
    end-effector touched (and which one the fingers caught), `_observation` draws the RGB-D image.
    Observation uint8 [4, size, size]: RGB and height channel. Action: Discrete(2 * R * size * size)
    (see `encode_action`). Reward 0; truncated after `max_steps` actions. `info`: interaction, primitive,
    rotation, pixel (y, x), moved (sum of the objects' centre displacements), grasped, respawned (names),
    objects (names) and poses ([n, 3]: x, y, angle).

    The camera is noise-free by default. `camera_noise` > 0 adds to every image it returns fresh Gaussian
    pixel noise of that standard deviation (intensity levels of 255, every channel, rounded and clipped),
    as a real RGB-D camera's sensor noise; `camera_shift` > 0 moves every image by a random whole number of
    pixels, up to that many each way (edges repeated), as a camera that is not held still. Both are drawn
    from a stream of the env's seed that no other draw uses, so the tables' layouts do not change with them.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        size: int = 64,
        rotations: int = 8,
        n_objects: int = 1,
        object_set: str = "train",
        max_steps: int = 10,
        camera_noise: float = 0.0,
        camera_shift: int = 0,
        render_mode: str | None = None,
    ):
        shapes = shapes_of(object_set)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unknown render_mode {render_mode!r}: choose None or 'rgb_array'")
        if size < MIN_SIZE:
            raise ValueError(f"size must be at least {MIN_SIZE} pixels, got {size}")
        if rotations < 1:
            raise ValueError(f"rotations must be at least 1, got {rotations}")
        if not 1 <= n_objects <= min(MAX_OBJECTS, len(shapes)):
            most = min(MAX_OBJECTS, len(shapes))
            raise ValueError(f"n_objects must lie in [1, {most}] for set {object_set!r}, got {n_objects}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        if not (camera_noise >= 0 and np.isfinite(camera_noise)):
            raise ValueError(f"camera_noise must be a standard deviation of 0 or more (intensity levels), got {camera_noise}")
        if not 0 <= camera_shift < size // 4:
            raise ValueError(
                f"camera_shift must lie in [0, {size // 4 - 1}] pixels for a {size}-pixel image, got {camera_shift}"
            )
        self.camera_noise, self.camera_shift = float(camera_noise), int(camera_shift)
        self._camera_rng: np.random.Generator | None = None
        self.size, self.rotations, self.n_objects, self.max_steps = size, rotations, n_objects, max_steps
        self.object_set, self.shapes, self.render_mode = object_set, shapes, render_mode
        self.by_name = {shape.name: shape for shape in shapes}
        self.observation_space = spaces.Box(0, 255, shape=(4, size, size), dtype=np.uint8)
        self.action_space = spaces.Discrete(len(PRIMITIVES) * rotations * size * size)
        self.objects: list[ObjectShape] = []
        self.steps = 0
        self._obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New objects at random free poses; `options` may name them ("objects") and fix their poses ("poses")."""
        super().reset(seed=seed)
        options = options or {}
        names = options.get("objects")
        if names is None:
            chosen = self.np_random.choice(len(self.shapes), size=self.n_objects, replace=False)
            self.objects = [self.shapes[i] for i in chosen]
        else:
            unknown = [n for n in names if n not in self.by_name]
            if unknown or not 1 <= len(names) <= MAX_OBJECTS or len(set(names)) != len(names):
                raise ValueError(
                    f"options['objects'] must be 1 to {MAX_OBJECTS} distinct names of set {self.object_set!r}, "
                    f"from {', '.join(self.by_name)}; got {names}"
                )
            self.objects = [self.by_name[n] for n in names]
        poses = options.get("poses")
        if poses is None:
            poses = []
            for shape in self.objects:
                poses.append(self._free_pose(shape, list(zip(self.objects, poses))))
        elif np.shape(poses) != (len(self.objects), 3):
            raise ValueError(f"options['poses'] must be {len(self.objects)} rows (x, y, angle), got shape {np.shape(poses)}")
        self._build(self.objects, np.asarray(poses, dtype=float))
        self.steps = 0
        self._obs = self._observation()
        if seed is not None or self._camera_rng is None:
            self._camera_rng = np.random.default_rng(None if seed is None else [seed, CAMERA_STREAM])
        return self._camera(self._obs), self._info(False, None, None, None, 0.0, False, ())

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset before step")
        if not self.action_space.contains(action):
            raise ValueError(
                f"action {action!r} is not in {self.action_space}: (primitive, rotation, y, x), see encode_action"
            )
        primitive, rotation, y, x = decode_action(int(action), self.rotations, self.size)
        point, angle = pixel_to_table(y, x, self.size), rotation * 2 * np.pi / self.rotations
        before = self.poses()
        touched, grasped = self._run_primitive(primitive, point, angle, before)
        after = self.poses()
        moved = float(np.linalg.norm(after[:, :2] - before[:, :2], axis=1).sum())
        respawned = self._respawn_fallen()
        self.steps += 1
        if respawned or not np.array_equal(after, before):
            self._obs = self._observation()
        info = self._info(bool(touched), PRIMITIVES[primitive], rotation, (y, x), moved, grasped is not None, respawned)
        return self._camera(self._obs), 0.0, False, self.steps >= self.max_steps, info

    def _camera(self, image: np.ndarray) -> np.ndarray:
        """What the camera returns of the drawn image: a copy, with its noise and shift if it has them."""
        if self.camera_shift:
            s = self.camera_shift
            dy, dx = self._camera_rng.integers(-s, s + 1, size=2)
            padded = np.pad(image, ((0, 0), (s, s), (s, s)), mode="edge")
            image = padded[:, s - dy : s - dy + self.size, s - dx : s - dx + self.size]
        if not self.camera_noise:
            return image.copy()
        noisy = image + self._camera_rng.normal(0.0, self.camera_noise, size=image.shape)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)

    def render(self):
        """The RGB part of the current observation (noise-free), [size, size, 3]."""
        if self.render_mode != "rgb_array" or self._obs is None:
            return None
        return np.ascontiguousarray(self._obs[:3].transpose(1, 2, 0))

    def polygons(self) -> list[np.ndarray]:
        """Each object's footprint on the table now: vertices [k, 2] in table units."""
        return [place_polygon(shape.vertices, pose) for shape, pose in zip(self.objects, self.poses())]

    def _run_primitive(
        self, primitive: int, point: np.ndarray, angle: float, poses: np.ndarray
    ) -> tuple[set[int], int | None]:
        """The touched objects and the caught one (or None), by the rules in the module docstring."""
        feet = effector_footprints(primitive, point, angle)
        polygons = [place_polygon(shape.vertices, pose) for shape, pose in zip(self.objects, poses)]
        landed = {i for i, polygon in enumerate(polygons) if any(convex_overlap(foot, polygon) for foot in feet)}
        if landed:
            self._knock(sorted(landed), point, poses, polygons)
            return landed, None
        a, b, radius = effector_sweep(primitive, point, angle)
        reach = radius + np.array([shape.radius for shape in self.objects])
        if np.all(segment_distance(poses[:, :2], a, b) > reach):
            return set(), None
        direction = np.array([np.cos(angle), np.sin(angle)])
        if primitive == PUSH:
            return self._push(point, direction), None
        return self._grasp(point, direction)

    def _knock(self, landed: list[int], point: np.ndarray, poses: np.ndarray, polygons: list[np.ndarray]) -> None:
        """Slide each object the effector came down on KNOCK_DISTANCE away from `point`, where it stays clear of the others."""
        poses, polygons = poses.copy(), list(polygons)
        for i in landed:
            away = poses[i, :2] - point
            away = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-9 else np.array([1.0, 0.0])
            pose = poses[i] + np.array([*(KNOCK_DISTANCE * away), 0.0])
            moved = polygons[i] + KNOCK_DISTANCE * away
            if not any(convex_overlap(moved, other) for j, other in enumerate(polygons) if j != i):
                self._set_pose(i, pose)
                polygons[i], poses[i] = moved, pose

    def _respawn_fallen(self) -> tuple[str, ...]:
        fallen = self._fallen()
        for i in fallen:
            others = [(shape, pose) for j, (shape, pose) in enumerate(zip(self.objects, self.poses())) if j != i]
            self._set_pose(i, self._free_pose(self.objects[i], others))
        return tuple(self.objects[i].name for i in fallen)

    def _fallen(self) -> list[int]:
        """The objects that left the table: centre outside it."""
        xy = self.poses()[:, :2]
        return [int(i) for i in np.flatnonzero(np.any((xy < 0) | (xy > 1), axis=1))]

    def _free_pose(self, shape: ObjectShape, others: list[tuple[ObjectShape, np.ndarray]]) -> np.ndarray:
        """A random pose whose bounding circle keeps PLACEMENT_MARGIN from the border and the others' circles."""
        low = BORDER + shape.radius + PLACEMENT_MARGIN
        for _ in range(1000):
            xy = self.np_random.uniform(low, 1 - low, size=2)
            if all(np.linalg.norm(xy - pose[:2]) > shape.radius + other.radius + PLACEMENT_MARGIN for other, pose in others):
                return np.array([*xy, self.np_random.uniform(-np.pi, np.pi)])
        raise RuntimeError(f"no free place on the table for {shape.name!r} after 1000 tries")

    def _info(self, interaction, primitive, rotation, pixel, moved, grasped, respawned) -> dict:
        return {
            "interaction": interaction,
            "primitive": primitive,
            "rotation": rotation,
            "pixel": pixel,
            "moved": moved,
            "grasped": grasped,
            "respawned": respawned,
            "objects": tuple(s.name for s in self.objects),
            "poses": self.poses(),
        }

    @abstractmethod
    def _build(self, shapes: list[ObjectShape], poses: np.ndarray) -> None:
        """Put these shapes on the table at these poses [n, 3], at rest."""

    @abstractmethod
    def poses(self) -> np.ndarray:
        """The objects' poses [n, 3]: centroid x, y and angle, table frame."""

    @abstractmethod
    def _set_pose(self, index: int, pose: np.ndarray) -> None:
        """Move one object to a pose, at rest."""

    @abstractmethod
    def _push(self, start: np.ndarray, direction: np.ndarray) -> set[int]:
        """Push from `start` PUSH_DISTANCE along `direction`; return the objects the pusher touched."""

    @abstractmethod
    def _grasp(self, centre: np.ndarray, direction: np.ndarray) -> tuple[set[int], int | None]:
        """Close the fingers at `centre` along `direction`; return the objects touched and the one caught."""

    @abstractmethod
    def _observation(self) -> np.ndarray:
        """The RGB-D image uint8 [4, size, size]."""
