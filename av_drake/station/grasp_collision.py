"""Convex collision pieces of a grasp object (:mod:`av_drake.station.grasp_station`'s physics).

A single convex hull fills every concavity a grasp looks for, so the grasp station gives an
object the convex hulls of horizontal slabs of its mesh (:func:`sliced_collision_meshes`), the
bottom slab split into columns so the object rests on several contact points, cached as OBJ
files under ``$AV_DRAKE_CACHE`` or ``~/.cache/av_drake``.
"""

import hashlib
import os
import re
from pathlib import Path

import numpy as np

from av_drake.station.objects import ObjectSpec, object_sdf


def _obj_mesh(path: Path) -> tuple:
    """(vertices (N, 3), triangles (M, 3) zero-based) of an OBJ file (polygons fanned)."""
    vertices, faces = [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
                if len(idx) < 3 or any(not 0 <= i < len(vertices) for i in idx):
                    raise ValueError(f"mesh {path}: face {line.strip()!r} names a vertex it does not have "
                                     f"({len(vertices)} vertices before it) or fewer than 3")
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    if not vertices or not faces:
        raise ValueError(f"mesh {path}: needs 'v' and 'f' lines")
    return np.asarray(vertices, float), np.asarray(faces, int)


def slab_points(vertices, triangles, z0: float, z1: float) -> np.ndarray:
    """Points whose convex hull is the hull of the mesh surface between heights z0 and z1.

    The mesh vertices inside the slab plus every crossing of a triangle edge with the planes
    z = z0 and z = z1 (so a slab between two vertex rings still gets its cross-sections).
    """
    inside = vertices[(vertices[:, 2] >= z0) & (vertices[:, 2] <= z1)]
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    cuts = [inside]
    for z in (z0, z1):
        crossing = (a[:, 2] - z) * (b[:, 2] - z) < 0
        s = (z - a[crossing, 2]) / (b[crossing, 2] - a[crossing, 2])
        cuts.append(a[crossing] + s[:, None] * (b[crossing] - a[crossing]))
    return np.concatenate(cuts)


def _clip(polygon: np.ndarray, axis: int, value: float, keep_above: bool) -> np.ndarray:
    """Sutherland-Hodgman: the part of a convex ``polygon`` (K, 3) on one side of the plane
    ``x[axis] = value`` (``keep_above``: where ``x[axis] >= value``)."""
    out = []
    n = len(polygon)
    for i in range(n):
        a, b = polygon[i], polygon[(i + 1) % n]
        da = (a[axis] - value) if keep_above else (value - a[axis])
        db = (b[axis] - value) if keep_above else (value - b[axis])
        if da >= 0:
            out.append(a)
        if (da >= 0) != (db >= 0):
            out.append(a + (b - a) * (da / (da - db)))
    return np.asarray(out, float).reshape(-1, 3)


def box_points(vertices, triangles, lo, hi) -> np.ndarray:
    """Points whose convex hull is the hull of the mesh surface inside the box [lo, hi] (3,):
    every triangle clipped to the box (so a face crossing the box without a vertex in it counts)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    tri = vertices[triangles]  # (M, 3, 3)
    near = np.all(tri.max(axis=1) >= lo, axis=1) & np.all(tri.min(axis=1) <= hi, axis=1)
    points = []
    for polygon in tri[near]:
        for axis in range(3):
            polygon = _clip(polygon, axis, lo[axis], True)
            if len(polygon):
                polygon = _clip(polygon, axis, hi[axis], False)
            if not len(polygon):
                break
        points.append(polygon)
    return np.concatenate(points) if points else np.zeros((0, 3))


def _cache_root() -> Path:
    root = os.environ.get("AV_DRAKE_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "av_drake"


def sliced_collision_meshes(spec: ObjectSpec, slab: float, tile: float = 0.0) -> list:
    """Convex collision pieces of an object: the convex hulls of horizontal slabs of its mesh.

    A single convex hull fills every concavity the grasp synthesis looks for (a glass's stem,
    a bottle's neck), so fingers closing there would meet the hull, not the object.  Slabs of
    thickness ``slab`` keep concavities along the height (objects stand upright on the
    turntable).  ``tile > 0`` splits the bottom slab, the one the object stands on, into
    ``tile`` x ``tile`` m columns (each the hull of the mesh surface clipped to it,
    :func:`box_points`): point contact gives one contact per geometry pair, so a wide flat
    bottom (a racket lying on the turntable) would rest on one point that wanders over it,
    and the object crept over the turntable; several pieces give several support points.
    The pieces are written as OBJ files (cached by mesh content, slab and tile) and returned
    as paths, bottom first.
    """
    from scipy.spatial import ConvexHull, QhullError

    mesh = Path(spec.mesh)
    key_text = f"{spec.scale:.9g} {slab:.9g}" + (f" {tile:.9g}" if tile > 0 else "")
    key = hashlib.sha256(mesh.read_bytes() + key_text.encode()).hexdigest()[:16]
    folder = _cache_root() / "collision" / f"{spec.name}-{key}"
    done = folder / "COMPLETE"
    if done.is_file():
        return [folder / name for name in done.read_text().split()]
    vertices, triangles = _obj_mesh(mesh)
    vertices = vertices * spec.scale
    z_lo, z_hi = vertices[:, 2].min(), vertices[:, 2].max()
    n = max(1, int(np.ceil((z_hi - z_lo) / slab - 1e-9)))
    edges = np.linspace(z_lo, z_hi, n + 1)
    tmp = folder.with_name(folder.name + f".tmp{os.getpid()}")
    tmp.mkdir(parents=True, exist_ok=True)
    pieces = []  # (file name, points)
    for i in range(n):
        if i == 0 and tile > 0:
            lo, hi = vertices.min(axis=0), vertices.max(axis=0)
            xs = np.linspace(lo[0], hi[0], max(1, int(np.ceil((hi[0] - lo[0]) / tile - 1e-9))) + 1)
            ys = np.linspace(lo[1], hi[1], max(1, int(np.ceil((hi[1] - lo[1]) / tile - 1e-9))) + 1)
            for a in range(len(xs) - 1):
                for b in range(len(ys) - 1):
                    pieces.append((f"slab_{i:03d}_{a:02d}_{b:02d}.obj", box_points(
                        vertices, triangles, [xs[a], ys[b], edges[0]], [xs[a + 1], ys[b + 1], edges[1]])))
        else:
            pieces.append((f"slab_{i:03d}.obj", slab_points(vertices, triangles, edges[i], edges[i + 1])))
    names = []
    for name, points in pieces:
        try:
            hull = ConvexHull(points)
        except (QhullError, ValueError, IndexError):
            continue  # a flat or empty piece adds nothing solid
        used = np.unique(hull.simplices)
        remap = {int(v): k + 1 for k, v in enumerate(used)}
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in points[used]]
        lines += ["f " + " ".join(str(remap[int(v)]) for v in tri) for tri in hull.simplices]
        names.append(name)
        (tmp / names[-1]).write_text("\n".join(lines) + "\n")
    (tmp / "COMPLETE").write_text("\n".join(names) + "\n")
    folder.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.replace(tmp, folder)
    except OSError:  # another process wrote the same pieces first
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
    return [folder / name for name in names]


def physics_object_sdf(spec: ObjectSpec, slab: float, stiffness: float | None = None,
                       dissipation: float | None = None, tile: float = 0.0) -> str:
    """``object_sdf(spec)`` with its collision replaced by :func:`sliced_collision_meshes`.

    ``slab == 0`` keeps the object set's single convex hull; ``tile``: the bottom slab's
    columns (:func:`sliced_collision_meshes`).  ``stiffness`` (N/m) and
    ``dissipation`` (s/m, Hunt-Crossley) are written into every collision piece's proximity
    properties (None: Drake's default, which derives the stiffness from a 1 mm penetration
    under the plant's weights and lets a 40 N grip sink a centimetre into a light object).
    """
    text = object_sdf(spec)
    extra = ""
    if stiffness is not None:
        extra += f"\n          <drake:point_contact_stiffness>{stiffness:.9g}</drake:point_contact_stiffness>"
    if dissipation is not None:
        extra += f"\n          <drake:hunt_crossley_dissipation>{dissipation:.9g}</drake:hunt_crossley_dissipation>"
    if extra:
        text = text.replace("</drake:mu_static>", "</drake:mu_static>" + extra, 1)
    if slab == 0:
        return text
    match = re.search(r"<collision name=\"collision\">.*?</collision>", text, flags=re.S)
    props = re.search(r"<drake:proximity_properties>.*?</drake:proximity_properties>", match.group(0), flags=re.S)
    pieces = "\n      ".join(
        f"""<collision name="collision_{i}">
        <geometry><mesh><uri>file://{path}</uri><drake:declare_convex/></mesh></geometry>
        {props.group(0)}
      </collision>""" for i, path in enumerate(sliced_collision_meshes(spec, slab, tile)))
    return text[:match.start()] + pieces + text[match.end():]


def _closed_volume(vertices: np.ndarray, triangles: np.ndarray) -> float | None:
    """The volume enclosed by a triangle mesh (divergence theorem), or None if the surface is
    not closed and consistently oriented: every directed edge (vertices merged by position, so
    texture seams do not count) must appear once and its reverse once (a flipped face, an open
    rim or a dangling triangle gives None, not a wrong volume)."""
    _, merged = np.unique(np.round(vertices, 6), axis=0, return_inverse=True)
    tri = merged.reshape(-1)[triangles]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])
    tri = tri[keep]
    if len(tri) == 0:
        return None
    directed = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    unique, counts = np.unique(directed, axis=0, return_counts=True)
    edges = {(int(a), int(b)) for a, b in unique}
    if np.any(counts != 1) or any((b, a) not in edges for a, b in edges):
        return None
    a, b, c = (vertices[triangles[keep][:, k]] for k in range(3))
    return float(abs(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0)


def collision_fill(spec: ObjectSpec, slab: float, tile: float = 0.0) -> float | None:
    """How much the grasp station's collision shape of ``spec`` exceeds the object: (pieces'
    volume - mesh volume) / pieces' volume, for the pieces the physics uses
    (:func:`sliced_collision_meshes` with ``slab`` and ``tile``, the convex hulls of horizontal
    slabs, the bottom one in columns; ``slab`` 0: one hull). 0 for a shape each slab of which is
    convex (a box, a can, a bottle); larger where a slab is concave seen from above (an L, a U, a
    cup's inside), whose concave faces the fingers then meet as the filled hull. None when the
    mesh is not a closed, consistently oriented surface (its volume is undefined)."""
    from scipy.spatial import ConvexHull, QhullError

    vertices, triangles = _obj_mesh(Path(spec.mesh))
    vertices = vertices * spec.scale
    volume = _closed_volume(vertices, triangles)
    if volume is None or volume <= 0:
        return None
    if slab == 0:
        pieces = [vertices]
    else:
        pieces = [_obj_mesh(path)[0] for path in sliced_collision_meshes(spec, slab, tile)]
    hulls = 0.0
    for points in pieces:
        try:
            hulls += ConvexHull(points).volume
        except (QhullError, ValueError, IndexError):
            continue
    return max(0.0, 1.0 - volume / hulls) if hulls > 0 else None


#: The share of an object's grasp collision shape that may be empty before it is named
#: (:func:`collision_fill_warnings`): a quarter. The pieces of a faceted can or bottle are
#: 0-4% empty (the cross-section changes within a slab); an L-shaped bracket 2 cm thick and
#: 10 cm tall about 28%, and grasps on its inner faces hit the filled corner.
COLLISION_FILL_WARN = 0.25


def collision_fill_warnings(object_set, slab: float, tile: float = 0.0) -> list:
    """One sentence per object whose grasp collision shape is more than ``COLLISION_FILL_WARN``
    empty (:func:`collision_fill`): grasps on its concave faces meet the filled hull."""
    out = []
    for spec in object_set:
        fill = collision_fill(spec, slab, tile)
        if fill is not None and fill > COLLISION_FILL_WARN:
            out.append(f"{spec.name}: the grasping cell's collision shape of it (convex hulls of {slab * 100:g} cm "
                       f"horizontal slabs) is {100 * fill:.0f}% empty space: a concavity seen from above (an L, "
                       "a U, a cup's inside) is filled, so grasps on its concave faces hit the filled shape "
                       "(recognition is not affected)")
    return out
