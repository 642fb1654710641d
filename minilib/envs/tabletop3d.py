"""The tabletop of paper section 5.3 in MuJoCo (the paper's simulator), seen by a top-down RGB-D camera.

Each shape is a prism: a mesh of its footprint's vertices at the bottom and the top, whose convex hull
MuJoCo collides. The model holds every shape of the object set; those not on the table float far away
with collisions off, so one compiled model and one renderer serve every episode. The end-effector is
mocap bodies moved through the primitive step by step: a cylinder pusher and two finger boxes. Between
primitives they wait far above the camera, out of the image. An interaction is any contact between an
end-effector geom and an object geom; an object in contact rides over the low rim (contact bits switch
its rim contacts off) and falls off the table's edge. The orthographic camera maps the table onto
the image exactly; depth becomes height above the table. See `minilib.envs.tabletop` for the rules.

World frame: x = table x - 0.5, y = 0.5 - table y (MuJoCo's y points up the image), yaw = -angle.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402  (after MUJOCO_GL is chosen)
import numpy as np  # noqa: E402

from minilib.envs.tabletop import (  # noqa: E402
    BORDER,
    BORDER_RGB,
    FINGER_HALF,
    GRASP_WIDTH,
    HEIGHT_PER_LEVEL,
    PUSH_DISTANCE,
    PUSHER_RADIUS,
    TABLE_RGB,
    WALL_HEIGHT,
    ObjectShape,
    TabletopEnv,
)

CAMERA_HEIGHT = 1.0
PUSH_STEPS, GRASP_STEPS, SETTLE_STEPS = 100, 60, 60  # physics steps of 2 ms
EFFECTOR_BOTTOM, EFFECTOR_TOP = 0.004, 0.15  # the pusher and the fingers span these heights
PARKED_EFFECTOR = np.array([0.0, 0.0, 5.0])  # above the camera
TABLE, EFFECTOR, RIM = 1, 2, 4  # contact bits (contype = conaffinity): objects carry all three
ON_TABLE = TABLE | EFFECTOR | RIM
FALLEN_Z, TIPPED_COS = 0.0, 0.9  # below the table top, or the object's up axis tilted past ~25 degrees


def _rgba(rgb: tuple[int, int, int]) -> str:
    return " ".join(f"{c / 255:.4f}" for c in rgb) + " 1"


def _prism_vertices(shape: ObjectShape) -> str:
    """The footprint mirrored into the world frame, at the bottom and at the top, about the centroid."""
    half = shape.height / 2
    return " ".join(f"{x:.6f} {-y:.6f} {z:.6f}" for z in (-half, half) for x, y in shape.vertices)


def tabletop_mjcf(shapes: tuple[ObjectShape, ...]) -> str:
    """The MJCF of the table, its rim, every shape (parked, floating) and the mocap end-effector."""
    assets = "\n".join(
        f'<mesh name="mesh{i}" vertex="{_prism_vertices(s)}"/>'
        f'<material name="mat{i}" rgba="{_rgba(s.rgb)}" specular="0" shininess="0"/>'
        for i, s in enumerate(shapes)
    )
    bodies = "\n".join(
        f'<body name="object{i}" pos="{10 + i} 10 1" gravcomp="1"><freejoint/>'
        f'<geom type="mesh" mesh="mesh{i}" material="mat{i}" contype="0" conaffinity="0"/></body>'
        for i in range(len(shapes))
    )
    half, rim, rim_w = 0.5 - BORDER / 2, WALL_HEIGHT / 2, BORDER / 2
    walls = "\n".join(
        f'<geom type="box" pos="{x} {y} {rim}" size="{sx} {sy} {rim}" material="rim" contype="{RIM}" conaffinity="{RIM}"/>'
        for x, y, sx, sy in ((half, 0, rim_w, 0.5), (-half, 0, rim_w, 0.5), (0, half, 0.5, rim_w), (0, -half, 0.5, rim_w))
    )
    bits = f'contype="{EFFECTOR}" conaffinity="{EFFECTOR}"'
    half_z, mid_z = (EFFECTOR_TOP - EFFECTOR_BOTTOM) / 2, (EFFECTOR_TOP + EFFECTOR_BOTTOM) / 2
    finger = f'<geom type="box" size="{FINGER_HALF[0]} {FINGER_HALF[1]} {half_z}" pos="0 0 {mid_z}" {bits}/>'
    return f"""
<mujoco model="tabletop">
  <option timestep="0.002"/>
  <statistic extent="1" center="0 0 0"/>
  <visual>
    <map znear="0.05" zfar="2"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <default><geom contype="{TABLE}" conaffinity="{TABLE}"/></default>
  <asset>
    <material name="table" rgba="{_rgba(TABLE_RGB)}" specular="0" shininess="0"/>
    <material name="rim" rgba="{_rgba(BORDER_RGB)}" specular="0" shininess="0"/>
    {assets}
  </asset>
  <worldbody>
    <camera name="top" pos="0 0 {CAMERA_HEIGHT}" projection="orthographic" fovy="1"/>
    <geom type="box" pos="0 0 -0.05" size="0.5 0.5 0.05" material="table"/>
    {walls}
    {bodies}
    <body name="pusher" mocap="true" pos="{" ".join(map(str, PARKED_EFFECTOR))}">
      <geom type="cylinder" fromto="0 0 {EFFECTOR_BOTTOM} 0 0 {EFFECTOR_TOP}" size="{PUSHER_RADIUS}" {bits}/>
    </body>
    <body name="finger0" mocap="true" pos="{" ".join(map(str, PARKED_EFFECTOR))}">{finger}</body>
    <body name="finger1" mocap="true" pos="{" ".join(map(str, PARKED_EFFECTOR))}">{finger}</body>
  </worldbody>
</mujoco>"""


def _world(point: np.ndarray) -> np.ndarray:
    """A table point (x, y) in the world frame."""
    return np.array([point[0] - 0.5, 0.5 - point[1]])


def _yaw_quat(yaw: float) -> np.ndarray:
    """The quaternion of a turn by `yaw` about the world's z axis."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


class Tabletop3D(TabletopEnv):
    """Push and grasp convex prisms on a table: MuJoCo physics, a top-down RGB-D camera (see TabletopEnv)."""

    def __init__(self, **settings):
        """`settings`: those of TabletopEnv (size, rotations, objects, steps, camera, render mode)."""
        super().__init__(**settings)
        self.model = mujoco.MjModel.from_xml_string(tabletop_mjcf(self.shapes))
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, self.size, self.size)
        body = lambda name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        self.object_bodies = np.array([body(f"object{i}") for i in range(len(self.shapes))])
        self.object_geoms = np.array([self.model.body_geomadr[b] for b in self.object_bodies])
        self.qpos_at = self.model.jnt_qposadr[self.model.body_jntadr[self.object_bodies]]
        self.qvel_at = self.model.jnt_dofadr[self.model.body_jntadr[self.object_bodies]]
        self.pusher, *self.fingers = (self.model.body_mocapid[body(n)] for n in ("pusher", "finger0", "finger1"))
        self.effector_of_geom = np.full(self.model.ngeom, -1)  # geom -> 0 pusher, 1 and 2 fingers
        for k, name in enumerate(("pusher", "finger0", "finger1")):
            self.effector_of_geom[self.model.body_geomadr[body(name)]] = k
        self.active: list[int] = []  # the set indices of the objects on the table, in self.objects' order

    def close(self) -> None:
        self.renderer.close()

    def _build(self, shapes: list[ObjectShape], poses: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.active = [self.shapes.index(s) for s in shapes]
        on_table = np.isin(np.arange(len(self.shapes)), self.active)
        self.model.body_gravcomp[self.object_bodies] = np.where(on_table, 0.0, 1.0)
        self._collide(np.arange(len(self.shapes)), np.where(on_table, ON_TABLE, 0))
        self.object_of_geom = np.full(self.model.ngeom, -1)
        self.object_of_geom[self.object_geoms[self.active]] = np.arange(len(self.active))
        for i, pose in enumerate(poses):
            self._set_pose(i, pose)
        self._settle()

    def poses(self) -> np.ndarray:
        rows = []
        for k in self.active:
            x, y, _, w, qx, qy, qz = self.data.qpos[self.qpos_at[k] : self.qpos_at[k] + 7]
            yaw = np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            rows.append((x + 0.5, 0.5 - y, -yaw))
        return np.array(rows).reshape(-1, 3)

    def _set_pose(self, index: int, pose: np.ndarray) -> None:
        k = self.active[index]
        on_table = [*_world(pose[:2]), self.shapes[k].height / 2, *_yaw_quat(-pose[2])]
        self.data.qpos[self.qpos_at[k] : self.qpos_at[k] + 7] = on_table
        self.data.qvel[self.qvel_at[k] : self.qvel_at[k] + 6] = 0.0

    def _fallen(self) -> list[int]:
        """Off the table (centre outside it or below its top) or tipped over (the rules need upright prisms)."""
        mujoco.mj_kinematics(self.model, self.data)
        up = self.data.xmat[self.object_bodies[self.active]].reshape(-1, 3, 3)[:, 2, 2]
        z = self.data.xpos[self.object_bodies[self.active], 2]
        low = np.flatnonzero((z < FALLEN_Z) | (up < TIPPED_COS))
        return sorted(set(super()._fallen()) | {int(i) for i in low})

    def _collide(self, shapes: np.ndarray, bits: np.ndarray) -> None:
        """Set the contact bits of these shapes' geoms and bodies (MuJoCo filters by the body's bits first)."""
        for field, index in (("geom", self.object_geoms[shapes]), ("body", self.object_bodies[shapes])):
            getattr(self.model, f"{field}_contype")[index] = getattr(self.model, f"{field}_conaffinity")[index] = bits

    def _effector_step(self) -> list[tuple[int, int]]:
        """One physics step of a primitive; the (effector, object) pairs in contact after it. The rim is low:
        an object the end-effector presses on rides over it (its rim bit is off for the next step)."""
        mujoco.mj_step(self.model, self.data)
        pairs = []
        for a, b in self.data.contact.geom[: self.data.ncon]:
            for e, o in ((a, b), (b, a)):
                if self.effector_of_geom[e] >= 0 and self.object_of_geom[o] >= 0:
                    pairs.append((int(self.effector_of_geom[e]), int(self.object_of_geom[o])))
        pressed = np.isin(np.arange(len(self.active)), [o for _, o in pairs])
        self._collide(np.array(self.active), np.where(pressed, ON_TABLE & ~RIM, ON_TABLE))
        return pairs

    def _push(self, start: np.ndarray, direction: np.ndarray) -> set[int]:
        touched: set[int] = set()
        a, b = _world(start), _world(start + PUSH_DISTANCE * direction)
        for t in range(1, PUSH_STEPS + 1):
            self.data.mocap_pos[self.pusher] = [*(a + (b - a) * t / PUSH_STEPS), 0.0]
            touched |= {o for _, o in self._effector_step()}
        self._settle()
        return touched

    def _grasp(self, centre: np.ndarray, direction: np.ndarray) -> tuple[set[int], int | None]:
        touched, caught = set(), None
        c, u = _world(centre), _world(centre + direction) - _world(centre)
        self.data.mocap_quat[self.fingers] = _yaw_quat(float(np.arctan2(u[1], u[0])))
        travel = GRASP_WIDTH / 2 - FINGER_HALF[0]
        for t in range(GRASP_STEPS + 1):
            gap = GRASP_WIDTH / 2 - travel * t / GRASP_STEPS
            for finger, side in zip(self.fingers, (-1, 1)):
                self.data.mocap_pos[finger] = [*(c + side * gap * u), 0.0]
            pairs = self._effector_step()
            touched |= {o for _, o in pairs}
            held = {o for e, o in pairs if e == 1} & {o for e, o in pairs if e == 2}
            if held:
                caught = min(held)
                k = self.active[caught]
                self.data.qvel[self.qvel_at[k] : self.qvel_at[k] + 6] = 0.0
                break
        self._settle()
        return touched, caught

    def _settle(self) -> None:
        """Lift the end-effector away and let the objects come to rest."""
        self.data.mocap_pos[:] = PARKED_EFFECTOR
        self._collide(np.array(self.active), ON_TABLE)
        for _ in range(SETTLE_STEPS):
            mujoco.mj_step(self.model, self.data)

    def _observation(self) -> np.ndarray:
        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, "top")
        self.renderer.disable_depth_rendering()
        rgb = self.renderer.render()
        self.renderer.enable_depth_rendering()
        height = CAMERA_HEIGHT - self.renderer.render()
        level = np.clip(np.round(height / HEIGHT_PER_LEVEL), 0, 255).astype(np.uint8)
        return np.concatenate([rgb.transpose(2, 0, 1), level[None]])
