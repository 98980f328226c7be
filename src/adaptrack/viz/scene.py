"""A meshcat scene of a robot arm: actual robot, translucent ghost, payloads, end-effector paths.

Layout of the meshcat tree (under the visualizer given to :class:`RobotScene`)::

    adaptrack/                 stage: shifted so the arm's bounding box is centred on the origin
      robot/<k>_<geometry>     one node per visual GeometryObject, placed by forward kinematics
      ghost/<k>_<geometry>     the same geometry for the desired motion q_d, translucent
      payloads/<k>_<name>      one node per payload-schedule entry, at the payload's CoM
      paths/actual, paths/desired    end-effector paths as line strips

meshcat is imported only inside functions, so ``import adaptrack.viz`` stays light.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from adaptrack.errors import AdaptrackError
from adaptrack.viz.meshes import coal_module, geometry_mesh

if TYPE_CHECKING:
    from adaptrack.model.rigid_body import Payload

__all__ = ["PayloadEntry", "RobotScene", "payload_box_size", "rgb_int"]

#: Colour of the actual end-effector path (RGB in [0, 1]).
ACTUAL_PATH_COLOR = (0.1, 0.35, 0.9)
#: Colour of the desired end-effector path.
DESIRED_PATH_COLOR = (0.95, 0.45, 0.05)
#: Colour of payload objects.
PAYLOAD_COLOR = (0.85, 0.15, 0.15)


class VizError(AdaptrackError):
    """A visualization input is inconsistent (shapes, schedule)."""


def rgb_int(rgb: Sequence[float] | np.ndarray) -> int:
    """RGB in [0, 1] to the 0xRRGGBB integer three.js materials use."""
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "geom"


@dataclass(frozen=True)
class PayloadEntry:
    """One payload attachment: the payload is drawn while ``t_on <= t < t_off`` (seconds)."""

    payload: Payload
    t_on: float
    t_off: float

    def attached(self, t: float) -> bool:
        """Whether the payload is attached at time ``t`` (s)."""
        return self.t_on <= t < self.t_off


def payload_box_size(mass: float, inertia) -> tuple[np.ndarray, np.ndarray]:
    """Equivalent box of a rigid body: same mass and principal moments of inertia.

    Args:
        mass: Mass in kg (> 0).
        inertia: 3x3 inertia about the CoM, kg m^2.

    Returns:
        ``(size, R)``: box edge lengths (3,) in metres along the principal axes, and the
        rotation (3, 3) whose columns are those axes in the payload frame.
    """
    inertia = np.asarray(inertia, dtype=float).reshape(3, 3)
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    i1, i2, i3 = moments
    sq = 6.0 / max(mass, 1e-9) * np.array([i2 + i3 - i1, i1 + i3 - i2, i1 + i2 - i3])
    size = np.sqrt(np.clip(sq, 1e-6, None))
    return size, axes


def _capsule_mesh(radius: float, length: float, n: int = 24, rings: int = 8):
    """Vertices/faces of a capsule along z, centred on the origin."""
    verts = []
    half = length / 2.0
    profile = []  # (z, r) from bottom pole to top pole
    for i in range(rings + 1):
        a = -math.pi / 2 + (math.pi / 2) * i / rings
        profile.append((-half + radius * math.sin(a), radius * math.cos(a)))
    for i in range(rings + 1):
        a = (math.pi / 2) * i / rings
        profile.append((half + radius * math.sin(a), radius * math.cos(a)))
    for z, r in profile:
        for j in range(n):
            phi = 2 * math.pi * j / n
            verts.append((r * math.cos(phi), r * math.sin(phi), z))
    faces = []
    for i in range(len(profile) - 1):
        for j in range(n):
            a, b = i * n + j, i * n + (j + 1) % n
            c, d = a + n, b + n
            faces += [(a, b, d), (a, d, c)]
    return np.array(verts, dtype=np.float32), np.array(faces, dtype=np.uint32)


def _z_cylinder(height: float, radius_top: float, radius_bottom: float):
    """A meshcat cylinder whose axis is z (three.js cylinders run along y)."""
    import meshcat.geometry as mg

    class _ZCylinder(mg.Cylinder):
        def intrinsic_transform(self):
            rot = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float)
            return rot.T  # meshcat flattens row-major; three.js reads column-major

    return _ZCylinder(height, radiusTop=radius_top, radiusBottom=radius_bottom)


def _primitive_geometry(geom):
    """meshcat geometry for a coal primitive, or ``None`` if unsupported."""
    import meshcat.geometry as mg

    coal = coal_module()
    if isinstance(geom, coal.Box):
        return mg.Box(list(2.0 * np.asarray(geom.halfSide)))
    if isinstance(geom, coal.Sphere):
        return mg.Sphere(float(geom.radius))
    if isinstance(geom, coal.Ellipsoid):
        return mg.Ellipsoid(list(np.asarray(geom.radii)))
    if isinstance(geom, coal.Capsule):
        v, f = _capsule_mesh(float(geom.radius), 2.0 * float(geom.halfLength))
        return mg.TriangularMeshGeometry(v, f)
    if isinstance(geom, coal.Cone):
        return _z_cylinder(2.0 * float(geom.halfLength), 0.0, float(geom.radius))
    if isinstance(geom, coal.Cylinder):
        r = float(geom.radius)
        return _z_cylinder(2.0 * float(geom.halfLength), r, r)
    return None


def _shape_geometry(shape):
    """meshcat geometry for a Payload ``shape`` tuple."""
    import meshcat.geometry as mg

    kind, dims = shape
    if kind == "box":
        return mg.Box([float(x) for x in dims])
    if kind == "sphere":
        return mg.Sphere(float(dims[0]))
    if kind == "cylinder":
        r, length = float(dims[0]), float(dims[1])
        return _z_cylinder(length, r, r)
    raise VizError(f"unknown payload shape {kind!r}")


def _as_schedule(schedule) -> list[PayloadEntry]:
    out = []
    for item in schedule or ():
        if isinstance(item, PayloadEntry):
            out.append(item)
            continue
        payload, t_on, t_off = item
        t_on, t_off = float(t_on), float(t_off)
        if not t_off >= t_on:
            raise VizError(f"payload schedule entry with t_off < t_on: {item!r}")
        out.append(PayloadEntry(payload, t_on, t_off))
    return out


class RobotScene:
    """Robot, ghost, payloads and end-effector paths in one meshcat visualizer.

    Args:
        vis: A ``meshcat.Visualizer`` (live server) or a recorder from :mod:`adaptrack.viz`.
        robot: A :class:`adaptrack.model.robots.Robot`.
        ghost: Draw the translucent ghost of the desired motion.
        payload_schedule: ``(payload, t_on, t_off)`` tuples (seconds; ``t_off`` may be
            ``math.inf``); a payload is drawn at ``payload.frame`` while attached.
        ghost_color: RGB in [0, 1] of the ghost.
        ghost_opacity: Ghost opacity in (0, 1].
        root: Name of the scene's node under ``vis``.
        frame_q: Configurations (k, nv) used to centre the stage and place the camera; the
            neutral configuration if ``None``.

    Attributes:
        robot_nodes: Paths (relative to the scene root) of the robot geometry nodes, in the
            order of ``robot.visual_model.geometryObjects``.
        ghost_nodes: Same for the ghost (empty without ghost).
        payload_nodes: One path per payload-schedule entry (its geometry is the child
            ``shape``; live playback toggles the child's ``visible``, animations the node's).
    """

    def __init__(
        self,
        vis,
        robot,
        *,
        ghost: bool = True,
        payload_schedule=(),
        ghost_color: Sequence[float] = (0.3, 0.75, 0.3),
        ghost_opacity: float = 0.3,
        root: str = "adaptrack",
        frame_q: np.ndarray | None = None,
    ):
        import meshcat.geometry as mg

        self.vis = vis
        self.robot = robot
        self.model = robot.model
        self.visual_model = robot.visual_model
        self.data = self.model.createData()
        self.gdata = pin.GeometryData(self.visual_model)
        self.root_name = root
        self.root = vis[root]
        self.schedule = _as_schedule(payload_schedule)
        self.has_ghost = bool(ghost)
        self.robot_nodes: list[str] = []
        self.node_geometry: list[int] = []  # index in visual_model of each robot node
        self.ghost_nodes: list[str] = []
        self.payload_nodes: list[str] = []
        self.triangle_counts: list[int] = []
        self._visible: dict[str, bool] = {}
        self._ee_frame = self._end_effector_frame()

        ghost_mat = mg.MeshPhongMaterial(
            color=rgb_int(ghost_color),
            opacity=float(ghost_opacity),
            transparent=True,
            depthWrite=False,
        )
        self._meshes = [geometry_mesh(gobj) for gobj in self.visual_model.geometryObjects]  # (also framing's)
        for k, (gobj, mesh) in enumerate(zip(self.visual_model.geometryObjects, self._meshes)):
            name = f"{k}_{_safe(gobj.name)}"
            rgba = np.asarray(gobj.meshColor, dtype=float)
            if mesh is not None:
                geometry = mg.TriangularMeshGeometry(mesh.vertices, mesh.faces, mesh.colors)
                plain = mg.TriangularMeshGeometry(mesh.vertices, mesh.faces)
                material = mg.MeshPhongMaterial(color=0xFFFFFF, vertexColors=True, flatShading=True, shininess=30)
                self.triangle_counts.append(mesh.n_triangles)
            else:
                geometry = _primitive_geometry(gobj.geometry)
                if geometry is None:
                    continue
                plain = geometry
                material = mg.MeshPhongMaterial(
                    color=rgb_int(rgba),
                    opacity=float(rgba[3]),
                    transparent=bool(rgba[3] < 1.0),
                )
                self.triangle_counts.append(0)
            self.root[f"robot/{name}"].set_object(geometry, material)
            self.robot_nodes.append(f"robot/{name}")
            self.node_geometry.append(k)
            if self.has_ghost:
                self.root[f"ghost/{name}"].set_object(plain, ghost_mat)
                self.ghost_nodes.append(f"ghost/{name}")

        payload_mat = mg.MeshPhongMaterial(color=rgb_int(PAYLOAD_COLOR), shininess=40)
        self._payload_offsets: list[np.ndarray] = []
        for k, entry in enumerate(self.schedule):
            p = entry.payload
            node = f"payloads/{k}_{_safe(getattr(p, 'name', '') or 'payload')}"
            offset = np.eye(4)
            offset[:3, 3] = np.asarray(p.com, dtype=float)
            if p.shape is not None:
                geometry = _shape_geometry(p.shape)
            else:
                size, axes = payload_box_size(float(p.mass), p.inertia)
                geometry = mg.Box(list(size))
                offset[:3, :3] = axes
            self.root[f"{node}/shape"].set_object(geometry, payload_mat)
            self.payload_nodes.append(node)
            self._payload_offsets.append(offset)
            self._frame_id(p.frame)  # fail early on unknown frames

        self.stage = np.eye(4)
        self.frame_camera(frame_q)
        q0 = pin.neutral(self.model)
        self.set_state(self.schedule[0].t_on if self.schedule else 0.0, q0, q0)

    # ------------------------------------------------------------------------------------------
    def _frame_id(self, name: str) -> int:
        # not model.getFrameId: it raises when a body and a joint share the name (z1)
        matches = [i for i, f in enumerate(self.model.frames) if f.name == name]
        if not matches:
            raise VizError(f"robot {self.robot.name!r} has no frame {name!r}")
        bodies = [i for i in matches if self.model.frames[i].type == pin.FrameType.BODY]
        return (bodies or matches)[0]

    def _end_effector_frame(self) -> int:
        name = getattr(self.robot, "end_effector", "") or ""
        if name and self.model.existFrame(name):
            return self._frame_id(name)
        return self.model.nframes - 1

    def placements(self, q: np.ndarray) -> list[np.ndarray]:
        """World placements (4x4, stage frame) of the visual geometries at ``q`` (nv,)."""
        q = np.asarray(q, dtype=float)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model, self.gdata)
        return [self.gdata.oMg[i].homogeneous for i in range(self.visual_model.ngeoms)]

    def end_effector_positions(self, q_traj: np.ndarray) -> np.ndarray:
        """End-effector positions (N, 3), metres, for a trajectory ``q_traj`` (N, nv)."""
        out = np.empty((len(q_traj), 3))
        for i, q in enumerate(np.asarray(q_traj, dtype=float)):
            pin.framesForwardKinematics(self.model, self.data, q)
            out[i] = self.data.oMf[self._ee_frame].translation
        return out

    def frame_camera(self, q_samples: np.ndarray | Sequence[np.ndarray] | None = None) -> None:
        """Centre the stage on the arm's bounding box and place the camera to frame it.

        Args:
            q_samples: Configurations (k, nv) whose union of bounding boxes is framed.
        """
        if q_samples is None:
            q_samples = [pin.neutral(self.model)]
        pts: Any = []  # corners, then stacked
        meshes = self._meshes
        for q in np.atleast_2d(np.asarray(q_samples, dtype=float)):
            for mesh, gobj, m in zip(meshes, self.visual_model.geometryObjects, self.placements(q)):
                if mesh is not None:
                    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
                    corners = np.array(
                        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
                    )
                else:
                    r = _primitive_radius(gobj.geometry)
                    corners = np.array([[-r, -r, -r], [r, r, r]])
                pts.append(corners @ m[:3, :3].T + m[:3, 3])
        pts = np.vstack(pts) if pts else np.zeros((1, 3))
        lo, hi = pts.min(0), pts.max(0)
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)
        self.stage = np.eye(4)
        self.stage[:3, 3] = -centre
        self.root.set_transform(self.stage)
        # keep meshcat's floor grid and axes with the robot base
        self.vis["/Grid"].set_transform(self.stage)
        self.vis["/Axes"].set_transform(self.stage)
        self.vis["/Axes"].set_property("visible", False)
        # camera (fov 75 deg vertical) looking at the origin from the front-right, above
        dist = 1.15 * radius / math.tan(math.radians(37.5))
        direction = np.array([1.0, 0.9, 0.75])
        eye = dist * direction / np.linalg.norm(direction)
        # the meshcat camera lives in a frame rotated +90 deg about x: local = (x, z, -y)
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(eye[0]), float(eye[2]), float(-eye[1])]
        )
        self.camera_distance = dist

    # ------------------------------------------------------------------------------------------
    def transforms(self, q: np.ndarray, q_d: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Node transforms (relative path -> 4x4) of robot, ghost and payloads.

        Args:
            q: Actual configuration (nv,), rad or m.
            q_d: Desired configuration (nv,), for the ghost; ``q`` if ``None``.
        """
        out: dict[str, np.ndarray] = {}
        for node, m in zip(self.robot_nodes, self._node_placements(q)):
            out[node] = m
        if self.has_ghost:
            qd = q if q_d is None else q_d
            for node, m in zip(self.ghost_nodes, self._node_placements(qd)):
                out[node] = m
        if self.payload_nodes:
            pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
            for node, entry, off in zip(self.payload_nodes, self.schedule, self._payload_offsets):
                fid = self._frame_id(entry.payload.frame)
                out[node] = self.data.oMf[fid].homogeneous @ off
        return out

    def _node_placements(self, q) -> list[np.ndarray]:
        all_m = self.placements(q)
        keep = []
        names = {n.split("/", 1)[1] for n in self.robot_nodes}
        for k, gobj in enumerate(self.visual_model.geometryObjects):
            if f"{k}_{_safe(gobj.name)}" in names:
                keep.append(all_m[k])
        return keep

    def arm_layout(self) -> dict:
        """Where the arm's nodes sit on the kinematic tree, to pose the arm at any configuration elsewhere.

        The report poses each controller's arm from its own q with this and forward kinematics
        of the kinematic model alone (no meshes): node transform (stage frame) =
        ``data.oMi[joint] @ placement``.

        Returns:
            ``{"nodes": [[path, joint, placement], ...]}``: every robot node's, then every
            payload node's, absolute meshcat path, the index of the Pinocchio joint it moves
            with, and its placement in that joint's frame (4x4 row-major, 16 floats).
        """
        root = "/" + "/".join(self.root.path.entries)
        nodes = []
        for node, k in zip(self.robot_nodes, self.node_geometry):
            g = self.visual_model.geometryObjects[k]
            nodes.append([f"{root}/{node}", int(g.parentJoint), np.asarray(g.placement.homogeneous).ravel().tolist()])
        for node, entry, offset in zip(self.payload_nodes, self.schedule, self._payload_offsets):
            frame = self.model.frames[self._frame_id(entry.payload.frame)]
            placement = np.asarray(frame.placement.homogeneous) @ offset
            nodes.append([f"{root}/{node}", int(frame.parentJoint), placement.ravel().tolist()])
        return {"nodes": nodes}

    def visibility(self, t: float) -> dict[str, bool]:
        """Payload node visibility at time ``t`` (s)."""
        return {n: e.attached(t) for n, e in zip(self.payload_nodes, self.schedule)}

    def set_state(self, t: float, q: np.ndarray, q_d: np.ndarray | None = None) -> None:
        """Show the robot at ``q`` (nv,), the ghost at ``q_d`` (nv,), payloads as of time ``t`` (s)."""
        for node, m in self.transforms(q, q_d).items():
            self.root[node].set_transform(m)
        # Live visibility goes on the payload's ``shape`` child; animations key the node itself.
        # (three.js' AnimationMixer only writes a property when its own last written value
        # changes, so the two must not share one property.)
        for node, vis_on in self.visibility(t).items():
            if self._visible.get(node) != vis_on:
                self.root[f"{node}/shape"].set_property("visible", vis_on)
                self._visible[node] = vis_on

    def reset_live_visibility(self) -> None:
        """Show every payload shape again, leaving visibility to a loaded animation."""
        for node in self.payload_nodes:
            self.root[f"{node}/shape"].set_property("visible", True)
            self._visible[node] = True

    def set_paths(self, q: np.ndarray | None = None, q_d: np.ndarray | None = None) -> None:
        """Draw the end-effector paths of trajectories ``q`` and ``q_d`` (N, nv) as lines."""
        import meshcat.geometry as mg

        for name, traj, color in (("actual", q, ACTUAL_PATH_COLOR), ("desired", q_d, DESIRED_PATH_COLOR)):
            if traj is None or len(traj) < 2:
                continue
            pts = self.end_effector_positions(traj).T.astype(np.float32)
            self.root[f"paths/{name}"].set_object(
                mg.Line(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=rgb_int(color)))
            )

    def set_visible(self, part: str, visible: bool) -> None:
        """Show or hide a whole part: ``"robot"``, ``"ghost"``, ``"payloads"`` or ``"paths"``."""
        self.root[part].set_property("visible", bool(visible))


def _primitive_radius(geom) -> float:
    coal = coal_module()
    if isinstance(geom, coal.Box):
        return float(np.linalg.norm(geom.halfSide))
    if isinstance(geom, coal.Sphere):
        return float(geom.radius)
    if isinstance(geom, (coal.Cylinder, coal.Capsule, coal.Cone)):
        return float(
            math.hypot(geom.radius, geom.halfLength) + (geom.radius if isinstance(geom, coal.Capsule) else 0.0)
        )
    if isinstance(geom, coal.Ellipsoid):
        return float(np.max(geom.radii))
    return 0.1
