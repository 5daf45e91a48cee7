"""The 3D view: the testbed's MuJoCo geometry in viser, posed from each snapshot.

Nodes: ``/testbed/<body>`` (one frame per body, its geoms as child meshes), ``/ghost/<body>``
(the robot subtree, translucent, at the reference-world pose), ``/forces/*`` (arrows: the
compensated wrench at the sensor, one per foot's contact force) and ``/trail`` (the last
few seconds of the robot base). viser only sends a pose that changed, so static bodies
cost nothing after the first frame.
"""

from __future__ import annotations

from collections import deque

import mujoco
import numpy as np
import trimesh
import viser

from app.engine.messages import Snapshot
from app.maths.rotations import quat_to_matrix
from app.ui.body_poses import BodyPoser, Poses

FORCE_SCALE_M_N = 0.01
"""Arrow length per newton [m/N] (10 N draws 10 cm)."""
MIN_ARROW_N = 0.05
TRAIL_POINTS = 60
WRENCH_RGB = (255, 140, 0)
FOOT_RGB = (220, 30, 30)
GHOST_RGB = (80, 160, 255)


def geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """The geom's surface as a mesh in its body's frame, or None for invisible geoms."""
    typ, size = int(model.geom_type[g]), model.geom_size[g]
    T = mujoco.mjtGeom
    if typ == T.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif typ == T.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size[:3])
    elif typ == T.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    elif typ == T.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    elif typ == T.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size[:3])
    elif typ == T.mjGEOM_PLANE:
        half = [s if s > 0 else 1.0 for s in size[:2]]
        mesh = trimesh.creation.box(extents=[2 * half[0], 2 * half[1], 0.002])
    elif typ == T.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
        f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
        mesh = trimesh.Trimesh(model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf])
    else:
        return None
    M = np.eye(4)
    M[:3, :3] = trimesh.transformations.quaternion_matrix(model.geom_quat[g])[:3, :3]
    M[:3, 3] = model.geom_pos[g]
    mesh.apply_transform(M)
    return mesh


def _visible_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    start, n = int(model.body_geomadr[body]), int(model.body_geomnum[body])
    return (
        [
            g
            for g in range(start, start + n)
            if model.geom_rgba[g][3] > 0 and model.geom_group[g] <= 2
        ]
        if start >= 0
        else []
    )


def body_name(model: mujoco.MjModel, b: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"


def add_robot_ghost(
    scene: viser.SceneApi,
    model: mujoco.MjModel,
    bodies: list[int],
    prefix: str,
    rgb: tuple[int, int, int] = GHOST_RGB,
    opacity: float = 0.3,
) -> dict[int, viser.FrameHandle]:
    """A translucent copy of the robot's bodies under ``prefix`` (hidden until posed):
    the µg reference ghost, or a plan preview's ghost (in one client's scene)."""
    frames: dict[int, viser.FrameHandle] = {}
    for b in bodies:
        geoms = _visible_geoms(model, b)
        if not geoms:
            continue
        name = body_name(model, b)
        frames[b] = scene.add_frame(f"{prefix}/{name}", show_axes=False, visible=False)
        for g in geoms:
            mesh = geom_mesh(model, g)
            if mesh is not None:
                scene.add_mesh_simple(
                    f"{prefix}/{name}/g{g}",
                    mesh.vertices,
                    mesh.faces,
                    color=rgb,
                    opacity=opacity,
                    cast_shadow=False,
                    receive_shadow=False,
                )
    return frames


def set_frames(frames: dict[int, viser.FrameHandle], poses: Poses) -> None:
    """Move each body's frame to its pose."""
    for b, h in frames.items():
        h.position = poses.xpos[b]
        h.wxyz = poses.xquat[b]


class TestbedScene:
    """Scene nodes for one viser server (shared by every client)."""

    def __init__(self, server: viser.ViserServer, model: mujoco.MjModel) -> None:
        self.server = server
        self.model = model
        self.poser = BodyPoser(model)
        self.frames: dict[int, viser.FrameHandle] = {}
        self.ghost: dict[int, viser.FrameHandle] = {}
        self.show_ghost = True
        self._trail: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/grid", width=3.0, height=3.0, cell_size=0.1, position=(0.5, 0, 0))
        for b in range(model.nbody):
            self._add_body(b)
        self.ghost = add_robot_ghost(server.scene, model, self.poser.robot_bodies, "/ghost")
        self.wrench_arrow = self._arrow("/forces/wrench", WRENCH_RGB)
        n_feet = sum(1 for b in range(model.nbody) if self._name(b).startswith("foot"))
        self.foot_arrows: list[viser.ArrowsHandle] = []
        self._n_feet = n_feet
        self.trail = server.scene.add_line_segments(
            "/trail",
            np.zeros((1, 2, 3), np.float32),
            (120, 120, 255),
            thickness=0.004,
            visible=False,
        )

    def _name(self, b: int) -> str:
        return body_name(self.model, b)

    def _add_body(self, b: int) -> None:
        geoms = _visible_geoms(self.model, b)
        if not geoms:
            return
        name = body_name(self.model, b)
        self.frames[b] = self.server.scene.add_frame(f"/testbed/{name}", show_axes=False)
        for g in geoms:
            mesh = geom_mesh(self.model, g)
            if mesh is None:
                continue
            rgba = self.model.geom_rgba[g]
            color = (int(255 * rgba[0]), int(255 * rgba[1]), int(255 * rgba[2]))
            self.server.scene.add_mesh_simple(
                f"/testbed/{name}/g{g}",
                mesh.vertices,
                mesh.faces,
                color=color,
                opacity=float(rgba[3]) if rgba[3] < 1 else None,
            )

    def _arrow(self, name: str, rgb: tuple[int, int, int]) -> viser.ArrowsHandle:
        return self.server.scene.add_arrows(
            name,
            np.zeros((1, 2, 3), np.float32),
            rgb,
            shaft_radius=0.006,
            head_radius=0.014,
            head_length=0.03,
            visible=False,
        )

    def update(self, snap: Snapshot) -> None:
        """Pose every body, arrow, the trail and the ghost from one snapshot."""
        poses = self.poser.poses(snap.q_arm_rad, snap.q_limbs_rad, snap.p_B_W, snap.quat_W_B)
        with self.server.atomic():
            self._set_frames(self.frames, poses)
            self._update_ghost(snap)
            self._update_forces(snap)
            self._update_trail(np.asarray(snap.p_B_W, float))

    def _set_frames(self, frames: dict[int, viser.FrameHandle], poses: Poses) -> None:
        set_frames(frames, poses)

    def _update_ghost(self, snap: Snapshot) -> None:
        show = self.show_ghost and snap.reference_p_B_W is not None
        if show:
            assert snap.reference_p_B_W is not None and snap.reference_quat_W_B is not None
            ghost = self.poser.poses(
                snap.q_arm_rad, snap.q_limbs_rad, snap.reference_p_B_W, snap.reference_quat_W_B
            )
            self._set_frames(self.ghost, ghost)
        for h in self.ghost.values():
            h.visible = show

    def _set_arrow(self, h: viser.ArrowsHandle, start: np.ndarray, force: np.ndarray) -> None:
        n = float(np.linalg.norm(force))
        if not np.isfinite(n) or n < MIN_ARROW_N:
            h.visible = False
            return
        length = n * FORCE_SCALE_M_N
        h.head_length = min(0.03, 0.4 * length)
        h.points = np.array([[start, start + force * FORCE_SCALE_M_N]], np.float32)
        h.visible = True

    def _update_forces(self, snap: Snapshot) -> None:
        if len(snap.samples.t_s):
            f_W = np.asarray(snap.samples.wrench_comp_B_W[-1, :3], float)
        else:
            f_W = quat_to_matrix(snap.quat_W_S) @ np.asarray(snap.wrench_S[:3], float)
        self._set_arrow(self.wrench_arrow, np.asarray(snap.p_S_W, float), f_W)
        forces, feet = np.asarray(snap.foot_force_W), np.asarray(snap.foot_pos_W)
        while len(self.foot_arrows) < len(forces):
            self.foot_arrows.append(
                self._arrow(f"/forces/foot{len(self.foot_arrows) + 1}", FOOT_RGB)
            )
        for h, p, f in zip(self.foot_arrows, feet, forces, strict=False):
            self._set_arrow(h, p, f)

    def _update_trail(self, p_B_W: np.ndarray) -> None:
        if self._trail and np.linalg.norm(p_B_W - self._trail[-1]) < 0.002:
            return
        if self._trail and np.linalg.norm(p_B_W - self._trail[-1]) > 0.5:
            self._trail.clear()  # a reset jumped the robot: start a new trail
        self._trail.append(p_B_W.copy())
        if len(self._trail) >= 2:
            pts = np.array(self._trail, np.float32)
            self.trail.points = np.stack([pts[:-1], pts[1:]], axis=1)
            self.trail.colors = np.full((len(pts) - 1, 2, 3), (120, 120, 255), np.uint8)
            self.trail.visible = True
