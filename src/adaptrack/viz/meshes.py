"""Triangle meshes of visual geometries, ready to ship to a meshcat viewer.

Why this module exists: meshcat 0.3.2 hands a ``.dae`` file to three.js's ``ColladaLoader``
and then flattens the loaded scene with its own ``merge_geometries`` (in ``main.min.js``).
When a Collada file holds several ``<geometry>`` elements and at least one of them has several
``<triangles>`` blocks with different materials (UR5's shoulder, upper arm, forearm and
wrists do), ``merge_geometries`` merges the geometries with one draw group per *geometry* and
an array of the geometries' materials, in which the multi-material entry is itself an array.
three.js cannot draw a group whose material is an array, so that whole sub-mesh silently
disappears (no console error), which is the "UR5 is missing parts" report of
example-robot-data#177 and meshcat-python#84/#152.

The fix here never lets three.js parse Collada: :func:`load_collada` reads the ``.dae`` XML
(geometries, ``<triangles>``/``<polylist>``/``<polygons>``, the node hierarchy with its
matrices, bound materials and their diffuse colours, the unit), and the result is sent as one
indexed triangle buffer per visual geometry with per-vertex colours (each material block keeps
its own vertices, so colours never bleed). The parsed mesh is checked against the mesh that
Pinocchio/coal loaded (same triangle count, same bounding box); if the check fails, or for
``.stl``/``.obj`` files, the coal BVH's own vertices and triangles are used with the URDF colour.
"""

from __future__ import annotations

import functools
import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["MeshData", "SubMesh", "announce_mesh_load", "coal_module", "geometry_mesh", "load_collada", "mesh_files"]

_DEFAULT_GRAY = (0.75, 0.75, 0.75)

#: What loading an arm's meshes costs, for the estimate of :func:`announce_mesh_load`: Pinocchio's
#: geometry (coal reading each file) and this module's parse, on the 2-core development machine
#: (Panda: 10 files, 10.5 MB, 1.6 s; UR5: 7 files, 6.7 MB, 1.3 s; xArm7: 8 files, 2.1 MB, 0.7 s;
#: at load average ~2): about 0.3 s plus 7 MB/s of the visual meshes.
MESH_LOAD_FIXED_S = 0.3
MESH_LOAD_BYTES_PER_S = 7e6


def mesh_files(robot) -> list[Path]:
    """The mesh files the URDF of ``robot`` names (``package://`` resolved against its package dirs)."""
    import re

    text = Path(robot.urdf_path).read_text(errors="replace")
    found: dict[str, Path] = {}
    for name in re.findall(r"<mesh\b[^>]*\bfilename\s*=\s*[\"']([^\"']+)[\"']", text):
        if name in found:
            continue
        if name.startswith("package://"):
            rest = name[len("package://") :]
            candidates = [Path(d) / rest for d in robot.package_dirs]
            candidates += [Path(d) / rest.split("/", 1)[-1] for d in robot.package_dirs]
        elif name.startswith("file://"):
            candidates = [Path(name[len("file://") :])]
        else:
            candidates = [Path(robot.urdf_path).parent / name]
        hit = next((c for c in candidates if c.is_file()), None)
        if hit is not None:
            found[name] = hit
    return list(found.values())


def announce_mesh_load(robot, out=None, threshold_s: float = 1.0) -> float:
    """Before the meshes of ``robot`` are loaded: one line saying so, when it will take ``threshold_s`` or more.

    Returns:
        The estimate [s] (:data:`MESH_LOAD_FIXED_S` plus the files' bytes at
        :data:`MESH_LOAD_BYTES_PER_S`; 0 when the URDF names no mesh file).
    """
    import sys

    files = mesh_files(robot)
    if not files:
        return 0.0
    size = sum(f.stat().st_size for f in files)
    estimate = MESH_LOAD_FIXED_S + size / MESH_LOAD_BYTES_PER_S
    if estimate >= threshold_s:
        print(
            f"adaptrack: loading {robot.name}'s meshes for the viewer ({len(files)} files, {size / 1e6:.1f} MB; "
            f"about {estimate:.0f} s) ...",
            file=out or sys.stderr,
            flush=True,
        )
    return estimate


@dataclass
class SubMesh:
    """One material block of a mesh.

    Attributes:
        name: Material (or geometry) name.
        n_triangles: Number of triangles of the block.
        color: RGB in [0, 1].
    """

    name: str
    n_triangles: int
    color: tuple[float, float, float]


@dataclass
class MeshData:
    """An indexed triangle mesh in the geometry object's local frame (metres).

    Attributes:
        vertices: (n, 3) float32 positions.
        faces: (m, 3) uint32 vertex indices.
        colors: (n, 3) float32 per-vertex RGB in [0, 1].
        submeshes: The material blocks, in the order of ``faces``.
        source: ``"collada"`` (own parser) or ``"coal"`` (Pinocchio's loaded BVH).
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    submeshes: list[SubMesh] = field(default_factory=list)
    source: str = "collada"

    @property
    def n_triangles(self) -> int:
        """Number of triangles."""
        return int(self.faces.shape[0])


def coal_module():
    """The collision library Pinocchio is built with (``coal``, or ``hppfcl`` before 3.0)."""
    try:
        import coal

        return coal
    except ImportError:  # pragma: no cover - older Pinocchio
        import hppfcl

        return hppfcl


# ----------------------------------------------------------------------------------------------
# Collada
# ----------------------------------------------------------------------------------------------


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(elem: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in elem if _local(c.tag) == name]


def _child(elem: ET.Element, name: str) -> ET.Element | None:
    for c in elem:
        if _local(c.tag) == name:
            return c
    return None


def _floats(text: str | None) -> np.ndarray:
    return np.array((text or "").split(), dtype=np.float64)


def _ints(text: str | None) -> np.ndarray:
    return np.array((text or "").split(), dtype=np.int64)


def _node_matrix(node: ET.Element) -> np.ndarray:
    """Compose a node's transform elements, in document order."""
    m = np.eye(4)
    for t in node:
        kind = _local(t.tag)
        v = _floats(t.text)
        if kind == "matrix":
            m = m @ v.reshape(4, 4)
        elif kind == "translate":
            step = np.eye(4)
            step[:3, 3] = v[:3]
            m = m @ step
        elif kind == "rotate":
            axis = v[:3] / (np.linalg.norm(v[:3]) or 1.0)
            a = math.radians(v[3])
            x, y, z = axis
            c, s, cc = math.cos(a), math.sin(a), 1 - math.cos(a)
            step = np.eye(4)
            step[:3, :3] = [
                [c + x * x * cc, x * y * cc - z * s, x * z * cc + y * s],
                [y * x * cc + z * s, c + y * y * cc, y * z * cc - x * s],
                [z * x * cc - y * s, z * y * cc + x * s, c + z * z * cc],
            ]
            m = m @ step
        elif kind == "scale":
            m = m @ np.diag([v[0], v[1], v[2], 1.0])
    return m


class _Collada:
    def __init__(self, path: Path):
        self.root = ET.parse(path).getroot()
        self.ids: dict[str, ET.Element] = {}
        for e in self.root.iter():
            i = e.get("id")
            if i:
                self.ids[i] = e

    def ref(self, url: str | None) -> ET.Element | None:
        if not url:
            return None
        return self.ids.get(url.lstrip("#"))

    def unit(self) -> float:
        asset = _child(self.root, "asset")
        unit = _child(asset, "unit") if asset is not None else None
        return float(unit.get("meter", "1")) if unit is not None else 1.0

    def material_color(self, material_id: str | None) -> tuple[float, float, float]:
        mat = self.ref(material_id)
        if mat is None:
            return _DEFAULT_GRAY
        inst = _child(mat, "instance_effect")
        effect = self.ref(inst.get("url")) if inst is not None else None
        if effect is None:
            return _DEFAULT_GRAY
        for tech in effect.iter():
            if _local(tech.tag) not in ("phong", "lambert", "blinn", "constant"):
                continue
            for slot in ("diffuse", "emission"):
                holder = _child(tech, slot)
                color = _child(holder, "color") if holder is not None else None
                if color is not None:
                    rgb = _floats(color.text)[:3]
                    if slot == "emission" and not rgb.any():
                        continue
                    return tuple(float(np.clip(x, 0.0, 1.0)) for x in rgb)  # type: ignore
        return _DEFAULT_GRAY

    def source_array(self, source_id: str) -> np.ndarray:
        src = self.ref(source_id)
        if src is None:
            raise ValueError(f"missing source {source_id}")
        if _local(src.tag) == "vertices":
            for inp in _children(src, "input"):
                if inp.get("semantic") == "POSITION":
                    return self.source_array(inp.get("source", ""))
            raise ValueError(f"vertices {source_id} without POSITION")
        arr = _child(src, "float_array")
        stride = 3
        tc = _child(src, "technique_common")
        acc = _child(tc, "accessor") if tc is not None else None
        if acc is not None:
            stride = int(acc.get("stride", "3"))
        values = _floats(arr.text if arr is not None else "")
        return values.reshape(-1, stride)[:, :3]

    def primitives(self, geometry: ET.Element):
        """Yield (material symbol, positions (n,3), triangles (m,3)) of a <geometry>."""
        mesh = _child(geometry, "mesh")
        if mesh is None:
            return
        for prim in mesh:
            kind = _local(prim.tag)
            if kind not in ("triangles", "polylist", "polygons"):
                continue
            inputs = _children(prim, "input")
            stride = 1 + max(int(i.get("offset", "0")) for i in inputs) if inputs else 1
            vin = next((i for i in inputs if i.get("semantic") == "VERTEX"), None)
            if vin is None:
                continue
            positions = self.source_array(vin.get("source", ""))
            voff = int(vin.get("offset", "0"))
            if kind == "triangles":
                p = _ints(_child(prim, "p").text if _child(prim, "p") is not None else "")  # type: ignore[union-attr]
                tris = p.reshape(-1, stride)[:, voff].reshape(-1, 3)
            else:
                if kind == "polylist":
                    # A missing element raises here: the caller falls back to the plain mesh.
                    counts = _ints(_child(prim, "vcount").text)  # type: ignore[union-attr]
                    polys_idx = p_split(
                        _ints(_child(prim, "p").text).reshape(-1, stride)[:, voff],  # type: ignore[union-attr]
                        counts,
                    )
                else:
                    polys_idx = [_ints(pe.text).reshape(-1, stride)[:, voff] for pe in _children(prim, "p")]
                fan = [(poly[0], poly[k], poly[k + 1]) for poly in polys_idx for k in range(1, len(poly) - 1)]
                tris = np.array(fan, dtype=np.int64).reshape(-1, 3)
            yield prim.get("material", ""), positions, tris

    def instances(self):
        """Yield (4x4 node matrix, <geometry>, {symbol: material id}) over the visual scene."""
        scene = _child(self.root, "scene")
        ivs = _child(scene, "instance_visual_scene") if scene is not None else None
        vscene = self.ref(ivs.get("url")) if ivs is not None else None
        if vscene is None:
            lib = _child(self.root, "library_visual_scenes")
            vscene = _child(lib, "visual_scene") if lib is not None else None
        if vscene is None:
            return

        def walk(node: ET.Element, parent: np.ndarray, depth: int):
            if depth > 64:
                return
            m = parent @ _node_matrix(node)
            for child in node:
                kind = _local(child.tag)
                if kind == "instance_geometry":
                    geom = self.ref(child.get("url"))
                    binding = {}
                    for im in child.iter():
                        if _local(im.tag) == "instance_material":
                            binding[im.get("symbol", "")] = im.get("target", "")
                    if geom is not None:
                        yield m, geom, binding
                elif kind == "node":
                    yield from walk(child, m, depth + 1)
                elif kind == "instance_node":
                    target = self.ref(child.get("url"))
                    if target is not None:
                        yield from walk(target, m, depth + 1)

        for node in _children(vscene, "node"):
            yield from walk(node, np.eye(4), 0)


def p_split(indices: np.ndarray, counts: np.ndarray) -> list[np.ndarray]:
    """Split a flat index list into polygons of the given vertex counts."""
    return np.split(indices, np.cumsum(counts)[:-1]) if len(counts) else []


@functools.lru_cache(maxsize=64)
def _load_collada_cached(path: str) -> MeshData:
    doc = _Collada(Path(path))
    root = np.diag([doc.unit()] * 3 + [1.0])
    verts, faces, colors, subs = [], [], [], []
    offset = 0
    for m, geom, binding in doc.instances():
        mw = root @ m
        for symbol, positions, tris in doc.primitives(geom):
            # drop degenerate triangles (two corners at the same point), as assimp does
            a, b, c = positions[tris[:, 0]], positions[tris[:, 1]], positions[tris[:, 2]]
            keep = ~((a == b).all(1) | (b == c).all(1) | (a == c).all(1))
            tris = tris[keep]
            if tris.size == 0:
                continue
            used, inverse = np.unique(tris.ravel(), return_inverse=True)
            local = positions[used]
            world = local @ mw[:3, :3].T + mw[:3, 3]
            if np.linalg.det(mw[:3, :3]) < 0:  # mirrored instance: keep faces outward
                tri_local = inverse.reshape(-1, 3)[:, ::-1]
            else:
                tri_local = inverse.reshape(-1, 3)
            color = doc.material_color(binding.get(symbol, symbol))
            verts.append(world)
            faces.append(tri_local + offset)
            colors.append(np.tile(color, (len(used), 1)))
            subs.append(SubMesh(symbol or geom.get("id", ""), int(tri_local.shape[0]), color))
            offset += len(used)
    if not verts:
        raise ValueError(f"{path}: no triangles found")
    return MeshData(
        np.vstack(verts).astype(np.float32),
        np.vstack(faces).astype(np.uint32),
        np.vstack(colors).astype(np.float32),
        subs,
        "collada",
    )


def load_collada(path: str | Path, scale=(1.0, 1.0, 1.0)) -> MeshData:
    """Read a Collada (``.dae``) file into a coloured triangle mesh.

    Args:
        path: The ``.dae`` file.
        scale: Per-axis scale applied after the file's own unit (the URDF ``scale``).

    Returns:
        The mesh in metres, one block of vertices per (instance, material) pair, with the
        material's diffuse colour as vertex colour.

    Raises:
        ValueError: If the file holds no triangles.
        xml.etree.ElementTree.ParseError: If the file is not XML.
    """
    base = _load_collada_cached(str(Path(path).resolve()))
    s = np.asarray(scale, dtype=np.float32).reshape(1, 3)
    return MeshData(base.vertices * s, base.faces, base.colors, list(base.submeshes), base.source)


# ----------------------------------------------------------------------------------------------
# Geometry objects
# ----------------------------------------------------------------------------------------------


def _bvh_arrays(geom) -> tuple[np.ndarray, np.ndarray] | None:
    coal = coal_module()
    if isinstance(geom, coal.BVHModelBase):
        n = geom.num_tris
        verts = np.asarray(geom.vertices(), dtype=np.float32)
        faces = np.empty((n, 3), dtype=np.uint32)
        for k in range(n):
            tri = geom.tri_indices(k)
            faces[k] = (tri[0], tri[1], tri[2])
        return verts, faces.reshape(-1, 3)
    if isinstance(geom, coal.ConvexBase):
        verts = np.asarray(geom.points(), dtype=np.float32)
        fan: list[tuple[int, int, int]] = []
        for k in range(geom.num_polygons):
            p = geom.polygons(k)
            poly = [p[j] for j in range(p.size())]
            fan.extend((poly[0], poly[j], poly[j + 1]) for j in range(1, len(poly) - 1))
        return verts, np.array(fan, dtype=np.uint32).reshape(-1, 3)
    return None


def _matches(parsed: MeshData, verts: np.ndarray, faces: np.ndarray) -> bool:
    # assimp (behind coal's loader) may drop a few more near-degenerate triangles.
    n_file, n_coal = parsed.n_triangles, int(faces.shape[0])
    if verts.size == 0 or not (0.95 * n_coal <= n_file <= 1.05 * n_coal + 2):
        return False
    lo_a, hi_a = parsed.vertices.min(0), parsed.vertices.max(0)
    lo_b, hi_b = verts.min(0), verts.max(0)
    tol = 1e-3 * max(float(np.max(hi_b - lo_b)), 1e-6) + 1e-6
    return bool(np.all(np.abs(lo_a - lo_b) <= tol) and np.all(np.abs(hi_a - hi_b) <= tol))


def geometry_mesh(geometry_object) -> MeshData | None:
    """Triangle mesh of a mesh-based Pinocchio ``GeometryObject``, or ``None`` for primitives.

    ``.dae`` files go through :func:`load_collada` (kept only when it agrees with the mesh
    Pinocchio loaded); anything else uses the loaded coal BVH / convex hull.  The URDF
    ``<material>`` colour (``meshColor``) wins when the URDF overrides the material.

    Args:
        geometry_object: A ``pin.GeometryObject`` of a visual model.

    Returns:
        The mesh in the geometry object's frame, scaled by ``meshScale``.
    """
    geom = geometry_object.geometry
    arrays = _bvh_arrays(geom)
    mesh_path = str(getattr(geometry_object, "meshPath", "") or "")
    rgba = np.asarray(geometry_object.meshColor, dtype=np.float32)[:3]
    parsed = None
    if mesh_path.lower().endswith(".dae") and Path(mesh_path).is_file():
        try:
            parsed = load_collada(mesh_path, tuple(geometry_object.meshScale))
        except Exception as exc:  # noqa: BLE001 - fall back to the BVH below
            warnings.warn(f"{mesh_path}: cannot parse Collada ({exc}); using plain mesh", stacklevel=2)
        if parsed is not None and arrays is not None and not _matches(parsed, *arrays):
            warnings.warn(
                f"{mesh_path}: parsed Collada differs from Pinocchio's mesh; using plain mesh",
                stacklevel=2,
            )
            parsed = None
    if parsed is not None:
        if getattr(geometry_object, "overrideMaterial", False):
            parsed.colors = np.tile(rgba, (parsed.vertices.shape[0], 1))
        return parsed
    if arrays is None:
        return None
    verts, faces = arrays
    color = tuple(float(c) for c in rgba)
    return MeshData(
        verts,
        faces,
        np.tile(rgba, (verts.shape[0], 1)).astype(np.float32),
        [SubMesh(geometry_object.name, int(faces.shape[0]), color)],  # type: ignore[arg-type]
        "coal",
    )
