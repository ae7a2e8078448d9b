"""What an object's OBJ mesh reads and needs, checked the way Drake reads it.

:func:`mesh_files` lists the materials and textures an OBJ names (for the object set's digest
and to refuse a missing file, which Drake would only log per view), and :func:`check_obj_mesh`
refuses a mesh Drake or the cells cannot use (no normals, no faces, no volume) when the object
set is loaded, before any scene is built.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: MTL statements that name a texture file.
_MTL_MAPS = ("map_", "bump", "disp", "decal", "norm", "refl")
#: The smallest extent (m, unscaled) a mesh may have along any axis: below it, it has no volume.
FLAT_M = 1e-9


def mesh_files(mesh) -> list:
    """The files an OBJ mesh reads besides itself: its ``mtllib`` materials and the textures
    they name (``map_Kd`` ...), resolved, in order of appearance, without repeats. A texture is
    read relative to the OBJ's folder, also when its MTL lies in another (as Drake's renderer
    reads it: checked by a render, the texture beside such an MTL is not found).

    Raises ValueError naming the mesh, the statement and the file when a file is missing
    (Drake would render the object without it and only log a warning per view), or when a
    ``map_Kd`` texture is not a PNG file (RenderEngineVtk reads PNG textures only: a JPEG
    leaves the object out of every camera image, with VTK errors but no failure).
    """
    mesh = Path(mesh)
    files = []

    def add(base: Path, token: str, where: str, hint: str = ""):
        f = (base / token).resolve()
        if not f.is_file():
            raise ValueError(f"mesh {mesh}: {where} names {token!r}, and {f} does not exist{hint}")
        if f not in files:
            files.append(f)
        return f

    with open(mesh, errors="replace") as lines:
        materials = [add(mesh.parent, name, "mtllib", _spaces_hint(mesh.parent, line.split()[1:]))
                     for line in lines if line.startswith("mtllib ") for name in line.split()[1:]]
    for mtl in materials:
        with open(mtl, errors="replace") as lines:
            for line in lines:
                words = line.split()
                if len(words) >= 2 and words[0].lower().startswith(_MTL_MAPS):
                    name = _texture_name(mesh.parent, words)
                    beside_mtl = mtl.parent != mesh.parent and (mtl.parent / name).is_file()
                    hint = (f" (it is beside the material, {mtl.parent / name}, but Drake reads textures "
                            f"relative to the OBJ's folder, {mesh.parent})") if beside_mtl else ""
                    f = add(mesh.parent, name, f"material {mtl.name}: {words[0]}", hint)
                    if words[0].lower() == "map_kd" and not _is_png(f):
                        raise ValueError(f"mesh {mesh}: material {mtl.name}: map_Kd names {name!r}, which is "
                                         "not a PNG file (Drake's RenderEngineVtk reads PNG textures only; "
                                         "convert it to PNG)")
    return files


def _texture_name(base: Path, words) -> str:
    """The file a texture statement names, as Drake's OBJ reader reads it (the rest of the line
    after options such as ``-s 1 1 1``: ``map_Kd my label.png``): the longest such tail that
    is a file, else the last word."""
    tails = (" ".join(words[k:]) for k in range(1, len(words) - 1))
    return next((name for name in tails if (base / name).is_file()), words[-1])


def _is_png(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(4) == b"\x89PNG"


def check_obj_mesh(mesh) -> None:
    """ValueError naming the mesh when its OBJ has no ``vn`` normals (Drake's parser refuses
    such a mesh only when a scene is built: a traceback deep in a run), no ``f`` faces (the
    grasp cell's collision slabs need them), or no volume (its vertices span no length along
    an axis: no inertia, no silhouette)."""
    normals = faces = False
    with open(mesh, errors="replace") as lines:
        for line in lines:
            normals = normals or line.startswith("vn ")
            faces = faces or line.startswith("f ")
    vertices = obj_vertices(Path(mesh))
    if not normals:
        raise ValueError(f"mesh {mesh} has no 'vn' normals, which Drake needs; export the OBJ with normals")
    if not faces:
        raise ValueError(f"mesh {mesh}: no 'f' face lines (a mesh needs 'v' and 'f' lines)")
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    for axis, length in zip("xyz", extent):
        if not length > FLAT_M:
            raise ValueError(f"mesh {mesh} is flat: its vertices span {length:g} m along {axis} "
                             f"(extent {extent[0]:g} x {extent[1]:g} x {extent[2]:g}); an object needs a volume")


def _spaces_hint(base: Path, names: list) -> str:
    """The hint for an ``mtllib`` line whose names, joined by spaces, are one existing file:
    OBJ separates ``mtllib`` names by spaces, so a file name with a space reads as several."""
    if len(names) > 1 and (base / " ".join(names)).is_file():
        return (f" (the file {' '.join(names)!r} exists: mtllib separates file names by spaces, so rename "
                "the material file without spaces)")
    return ""


def obj_vertices(mesh: Path) -> np.ndarray:
    """Return the (N, 3) ``v`` vertices of an OBJ file (unscaled)."""
    rows = []
    with open(mesh) as f:
        for number, line in enumerate(f, start=1):
            if line.startswith("v "):
                parts = line.split()
                try:
                    if len(parts) < 4:
                        raise ValueError
                    rows.append((float(parts[1]), float(parts[2]), float(parts[3])))
                except ValueError:
                    raise ValueError(f"mesh {mesh}, line {number}: malformed vertex line {line.strip()!r} "
                                     "(need 'v x y z', three numbers)") from None
    if not rows:
        raise ValueError(f"mesh {mesh}: no 'v' vertex lines")
    return np.asarray(rows, dtype=float)
