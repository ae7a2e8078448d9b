"""Object sets: YAML files listing textured OBJ meshes, and their Drake SDF models.

An object set is a YAML file::

    description: optional free text
    objects:
      - name: tea_box            # required; model instance name in the plant
        mesh: tea_box/tea_box.obj  # required; relative to the YAML file, or absolute
        scale: 1.0               # optional, > 0, uniform mesh scale
        mass: 0.2                # optional, kg, > 0
        kind: box                # optional free label (box, cylinder, bottle, ...)
        friction: 0.6            # optional Coulomb friction coefficient, > 0

Mesh convention: metres, z up, origin at the bottom centre of the object (so an
object placed at a support frame stands on it).  Textures come with the mesh
(``vt`` coordinates plus an MTL file with ``map_Kd``).

The built-in set (``av_drake.paths.builtin_object_set()``) is just one such file,
written by ``tools/make_objects.py``; nothing here knows its object names.

Each object becomes one SDF model named ``spec.name`` holding a single body named
``object_body_name(spec)`` (``"<name>_body"``), whose frame is the mesh frame.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from dataclasses import dataclass, fields
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
import yaml

from av_drake._checks import is_real
from av_drake._yaml import safe_load
from av_drake.station.model_names import reserved_model_names
from av_drake.station.obj_files import check_obj_mesh, mesh_files, obj_vertices

__all__ = [
    "ObjectSpec",
    "ObjectSet",
    "load_object_set",
    "mesh_bounds",
    "mesh_files",
    "min_width",
    "object_body_name",
    "object_sdf",
    "object_set_digest",
    "object_set_warnings",
]

_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_TOP_LEVEL_KEYS = ("objects", "description")


@dataclass(frozen=True)
class ObjectSpec:
    """One rigid object of a set.

    Attributes
    ----------
    name : str
        Unique name in its set; used as the Drake model instance name.
    mesh : pathlib.Path
        Absolute path of the OBJ mesh (metres, z up, origin at the bottom centre).
    scale : float
        Uniform scale applied to the mesh vertices.
    mass : float
        Mass in kg.
    kind : str
        Free label of the object's shape family (e.g. ``"box"``, ``"cylinder"``).
    friction : float
        Coulomb friction coefficient (static and dynamic) of its collision geometry.
    """

    name: str
    mesh: Path
    scale: float = 1.0
    mass: float = 0.2
    kind: str = "object"
    friction: float = 0.6


_ENTRY_KEYS = tuple(f.name for f in fields(ObjectSpec))


@dataclass(frozen=True)
class ObjectSet:
    """The validated contents of one object-set YAML file.

    Attributes
    ----------
    path : pathlib.Path
        The YAML file it was read from.
    objects : tuple of ObjectSpec
        The objects, in file order.
    """

    path: Path
    objects: tuple

    @property
    def names(self) -> tuple:
        """Object names, in file order."""
        return tuple(o.name for o in self.objects)

    def get(self, name: str) -> ObjectSpec:
        """Return the object called ``name``; ValueError listing the known names otherwise."""
        for o in self.objects:
            if o.name == name:
                return o
        raise ValueError(
            f"unknown object {name!r} in object set {self.path}; known objects: "
            + ", ".join(self.names)
        )

    def __len__(self) -> int:
        return len(self.objects)

    def __iter__(self):
        return iter(self.objects)


def _positive_float(value, where: str, key: str) -> float:
    """Return ``value`` as a finite positive float, else ValueError naming ``where``/``key``."""
    if not is_real(value):
        raise ValueError(f"{where}: {key} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{where}: {key} must be finite and > 0, got {value!r}")
    return v


def _parse_entry(entry, index: int, base: Path, path: Path) -> ObjectSpec:
    """Validate one ``objects`` entry and return its ObjectSpec."""
    where = f"object set {path}: objects[{index}]"
    if not isinstance(entry, dict):
        raise ValueError(f"{where} must be a mapping, got {entry!r}")
    unknown = [k for k in entry if k not in _ENTRY_KEYS]
    if unknown:
        raise ValueError(
            f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(_ENTRY_KEYS)})"
        )
    for key in ("name", "mesh"):
        if key not in entry:
            raise ValueError(f"{where}: missing required key {key!r}")
    name = entry["name"]
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(
            f"{where}: name must be a non-empty string of letters, digits, '_', '.', '-', "
            f"beginning with a letter, digit or '_', got {name!r}"
        )
    if name in reserved_model_names():
        raise ValueError(f"{where}: name {name!r} is the name of a model of the scene (an object's model is "
                         f"named after it); reserved: {', '.join(sorted(reserved_model_names()))}")
    where = f"object set {path}: object {name!r}"
    mesh = entry["mesh"]
    if not isinstance(mesh, str) or not mesh:
        raise ValueError(f"{where}: mesh must be a non-empty path string, got {mesh!r}")
    mesh_path = Path(mesh)
    if not mesh_path.is_absolute():
        mesh_path = base / mesh_path
    mesh_path = mesh_path.resolve()
    if mesh_path.suffix.lower() != ".obj":
        raise ValueError(f"{where}: mesh must be an .obj file, got {mesh_path}")
    if not mesh_path.is_file():
        raise ValueError(f"{where}: mesh file {mesh_path} does not exist")
    try:
        mesh_files(mesh_path)
        check_obj_mesh(mesh_path)
    except (OSError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from None
    kwargs = {}
    for key in ("scale", "mass", "friction"):
        if key in entry:
            kwargs[key] = _positive_float(entry[key], where, key)
    if "kind" in entry:
        if not isinstance(entry["kind"], str) or not entry["kind"]:
            raise ValueError(f"{where}: kind must be a non-empty string, got {entry['kind']!r}")
        kwargs["kind"] = entry["kind"]
    return ObjectSpec(name=name, mesh=mesh_path, **kwargs)


_LOADED: dict = {}


def load_object_set(path) -> ObjectSet:
    """Read and validate an object-set YAML file (parsed once per process and file version).

    The result is kept, keyed by the file's resolved path, modification time and size, so
    validating a scenario, building its station and naming its objects read the YAML once;
    an edited file is read again.

    Parameters
    ----------
    path : str or pathlib.Path
        The YAML file; relative mesh paths in it are relative to its folder.

    Returns
    -------
    ObjectSet

    Raises
    ------
    ValueError
        Naming the file and the bad entry or field: unreadable or malformed YAML,
        missing or empty ``objects``, an entry that is not a mapping, a missing
        ``name`` or ``mesh``, duplicate names, unknown keys, a missing or non-OBJ
        mesh file, a material or texture the mesh names that is missing
        (:func:`mesh_files`), a mesh without normals, faces or volume
        (:func:`~av_drake.station.obj_files.check_obj_mesh`), a non-positive or non-finite
        ``scale``/``mass``/``friction``.
    """
    path = Path(path).resolve()
    try:
        stat = path.stat()
        key = (path, stat.st_mtime_ns, stat.st_size)
        if key in _LOADED:
            return _LOADED[key]
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"object set {path}: cannot read file ({e})") from e
    try:
        data = safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(f"object set {path}: malformed YAML ({e})") from e
    if not isinstance(data, dict):
        raise ValueError(f"object set {path}: top level must be a mapping with key 'objects'")
    unknown = [k for k in data if k not in _TOP_LEVEL_KEYS]
    if unknown:
        raise ValueError(
            f"object set {path}: unknown top-level key {unknown[0]!r} "
            f"(allowed: {', '.join(_TOP_LEVEL_KEYS)})"
        )
    entries = data.get("objects")
    if entries is None:
        raise ValueError(f"object set {path}: missing key 'objects'")
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"object set {path}: 'objects' must be a non-empty list, got {entries!r}")
    specs = []
    seen = set()
    for i, entry in enumerate(entries):
        spec = _parse_entry(entry, i, path.parent, path)
        if spec.name in seen:
            raise ValueError(f"object set {path}: duplicate object name {spec.name!r}")
        seen.add(spec.name)
        specs.append(spec)
    _LOADED[key] = ObjectSet(path=path, objects=tuple(specs))
    return _LOADED[key]


def object_set_digest(object_set_path) -> str:
    """SHA-256 over the object-set YAML, the model files beside each of its meshes (meshes,
    materials, textures, YAML and model formats by suffix, not hidden files: ``_MODEL_SUFFIXES``)
    and the materials and textures a mesh names elsewhere (:func:`mesh_files`).

    Changes whenever the set's listing, a mesh, a material or a texture changes, so a
    model can tell which object set (version) it was trained on.
    """
    path = Path(object_set_path)
    digest = hashlib.sha256(path.read_bytes())
    specs = list(load_object_set(path))
    folders = sorted({spec.mesh.parent for spec in specs})
    for folder in folders:
        for f in sorted(p for p in folder.iterdir() if p.is_file() and _model_file(p)):
            digest.update(f.name.encode())
            digest.update(f.read_bytes())
    # Materials and textures a mesh names outside its own folder (e.g. tex/mug.png): their
    # path relative to the mesh's folder and their bytes. A set of flat mesh folders has
    # none, so its digest (and cached recognizer) is that of earlier versions.
    extra = {}
    for spec in specs:
        for f in mesh_files(spec.mesh):
            if f.parent not in folders:
                extra.setdefault(f, os.path.relpath(f, spec.mesh.parent).replace(os.sep, "/"))
    for f, name in sorted(extra.items()):
        digest.update(name.encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()


#: The files of a mesh folder the digest reads (besides those a mesh names): what can describe
#: an object. Notes, logs, an editor's swap file or a ``.DS_Store`` beside a mesh do not
#: change the set (nor retrain its recognizer, nor refuse a run folder).
_MODEL_SUFFIXES = frozenset({".obj", ".mtl", ".png", ".jpg", ".jpeg", ".yaml", ".yml", ".sdf", ".urdf",
                             ".gltf", ".glb", ".bin", ".ktx2", ".vtk", ".stl", ".dae", ".ply"})


def _model_file(path: Path) -> bool:
    return not path.name.startswith(".") and path.suffix.lower() in _MODEL_SUFFIXES


def mesh_bounds(spec: ObjectSpec) -> tuple:
    """Axis-aligned bounds of the scaled mesh vertices in the object frame.

    Returns
    -------
    lo, hi : (3,) ndarray
        Minimum and maximum corner, metres.

    Raises
    ------
    ValueError
        If the OBJ file has no vertex lines.
    """
    v = obj_vertices(Path(spec.mesh)) * spec.scale
    return v.min(axis=0), v.max(axis=0)


#: The object sizes the cells are built for (largest extent, m): the recognition viewsphere
#: is 0.35 m and the grippers open to about 0.1 m.
PLAUSIBLE_SIZE_M = (0.02, 0.5)


def min_width(spec: ObjectSpec) -> float:
    """The object's smallest width (m): the least extent of its scaled mesh along a facet normal
    of its convex hull (exact where the minimum is face against vertex, as for boxes, cylinders
    and bottles; an edge-against-edge minimum of an odd polyhedron is overestimated by a few %).
    A parallel gripper that opens less than this closes across the object nowhere."""
    from scipy.spatial import ConvexHull

    v = obj_vertices(Path(spec.mesh)) * spec.scale
    return float(np.ptp(v @ ConvexHull(v).equations[:, :3].T, axis=0).min())


def grasp_width_warnings(object_set: ObjectSet, approach_opening: float, max_opening: float | None = None) -> list:
    """One sentence per object wider in every direction than the grasping cell can grasp.

    Wider than ``approach_opening`` (m; the widest the fingers open,
    ``GraspingParams.approach_opening``): it fits between the open fingers nowhere, and the
    grasping protocol's runs of it fail, every method alike. Wider than ``max_opening`` only
    (the widest pair of contact points a grasp may have, measured in the image; None: not
    checked): a grasp across two flat parallel faces is refused (its contacts are the width
    apart), but a round outline is grasped along a chord narrower than its diameter (the
    unseen grasp set's 8.51 cm cylinder was held in each of its 18 protocol runs, with contact
    points 6.9-7.6 cm apart).
    """
    out = []
    for spec in object_set:
        w = min_width(spec)
        if w > approach_opening:
            out.append(f"{spec.name} is {w:.3g} m wide at its narrowest, more than the fingers open "
                       f"({approach_opening:.3g} m, GraspingParams.approach_opening = max_opening + pregrasp_margin): "
                       "the grasping cell cannot close its gripper around it (recognition is not affected)")
        elif max_opening is not None and w > max_opening:
            out.append(f"{spec.name} is {w:.3g} m wide at its narrowest, more than the widest grasp "
                       f"({max_opening:.3g} m between contact points, GraspingParams.max_opening): grasps across "
                       "flat parallel faces are refused; only a round outline's chord, narrower than its "
                       "diameter, can be grasped (recognition is not affected)")
    return out


def object_set_warnings(object_set: ObjectSet, radius: float = 0.35, fov_y_deg: float = 45.0) -> list:
    """What is legal but probably a mistake in an object set, one sentence each: two objects
    with the same mesh and scale (no recognizer can tell them apart), a largest extent outside
    ``PLAUSIBLE_SIZE_M`` (a unit slip in ``scale``), one larger than the camera sees at the
    viewsphere's ``radius`` (``2 radius tan(fov_y / 2)``; the defaults are the recognition and
    grasping cells': its silhouette is cut by the image border, so no grasp can be found), a
    mesh whose origin is not at its bottom centre (the objects stand on their frame's origin), a
    set of one object (what grasping takes, but no recognizer can be trained on it)."""
    view = 2.0 * radius * np.tan(np.deg2rad(fov_y_deg) / 2.0)
    warnings = []
    if len(object_set) == 1:
        warnings.append(f"one object only ({object_set.names[0]}): grasping works with it, but training a "
                        "recognizer (active recognition, the learning protocol) needs at least 2")
    seen = {}
    for spec in object_set:
        key = (Path(spec.mesh), float(spec.scale))
        if key in seen:
            warnings.append(f"{seen[key]} and {spec.name} use the same mesh {spec.mesh} at the same scale: "
                            "no recognizer can tell them apart")
        seen.setdefault(key, spec.name)
        lo, hi = mesh_bounds(spec)
        size = hi - lo
        extent = float(size.max())
        if not PLAUSIBLE_SIZE_M[0] <= extent <= PLAUSIBLE_SIZE_M[1]:
            warnings.append(f"{spec.name} is {' x '.join(f'{v:.3g}' for v in size)} m, its largest extent outside "
                            f"the {PLAUSIBLE_SIZE_M[0]:g}-{PLAUSIBLE_SIZE_M[1]:g} m the cells are built for "
                            f"(scale {spec.scale:g}: metres expected"
                            + ("; a smaller object can make the grasping cell's contact solve fail)"
                               if extent < PLAUSIBLE_SIZE_M[0] else ")"))
        elif extent > view:
            warnings.append(f"{spec.name} is {extent:.3f} m across, more than the {view:.2f} m the camera sees at "
                            f"the viewsphere radius {radius:g} m ({fov_y_deg:g} deg field of view): its image is "
                            "cut by the border (the grasp scorer finds no grasp on a cut silhouette)")
        tolerance = max(0.005, 0.1 * extent)
        centre = 0.5 * (lo[:2] + hi[:2])
        if abs(lo[2]) > tolerance or np.abs(centre).max() > tolerance:
            warnings.append(f"{spec.name}: the mesh's bottom centre is at ({centre[0]:.3f}, {centre[1]:.3f}, "
                            f"{lo[2]:.3f}) m, not at its origin: it will stand that far off its support")
        warnings += [f"{spec.name}: its texture {f.name} {problem}" for f in mesh_files(spec.mesh)
                     if f.suffix.lower() == ".png" for problem in _texture_problems(f)]
    return warnings


def _texture_problems(path: Path) -> list:
    """What in a PNG texture the cameras will not show as meant: transparency, 16-bit channels."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        return ["cannot be read as an image"]
    problems = ["has 16 bits per channel, which Drake's renderer does not read: save it with 8"] \
        if image.dtype != np.uint8 else []
    if image.ndim == 3 and image.shape[2] == 4 and (image[..., 3] < np.iinfo(image.dtype).max).any():
        problems.append("is partly transparent (alpha below opaque): the cameras see through the object there")
    return problems


def object_body_name(spec: ObjectSpec) -> str:
    """Name of the single body of ``object_sdf(spec)``: ``"<name>_body"``."""
    return f"{spec.name}_body"


def _box_inertia(mass: float, size: np.ndarray) -> tuple:
    """Principal moments (Ixx, Iyy, Izz) of a solid box of ``size`` (3,) about its centre."""
    x, y, z = size
    return (
        mass * (y * y + z * z) / 12.0,
        mass * (x * x + z * z) / 12.0,
        mass * (x * x + y * y) / 12.0,
    )


def object_sdf(spec: ObjectSpec) -> str:
    """SDF text of one free-floating model for ``spec``.

    The model is named ``spec.name`` with one body ``object_body_name(spec)`` whose
    frame is the mesh frame (bottom centre, z up).  Visual: the textured mesh.
    Collision: the same mesh declared convex (``<drake:declare_convex/>``), so Drake
    uses its convex hull.  Inertia: a solid box filling the mesh bounds, centred on
    them.  Mesh URIs are absolute ``file://`` paths, so the text can be parsed with
    ``Parser(plant).AddModelsFromString(text, "sdf")``.
    """
    lo, hi = mesh_bounds(spec)
    size = np.maximum(hi - lo, 1e-6)
    com = 0.5 * (lo + hi)
    ixx, iyy, izz = _box_inertia(spec.mass, size)
    uri = escape("file://" + str(Path(spec.mesh).resolve()))
    s = f"{spec.scale:.9g}"
    mu = f"{spec.friction:.9g}"
    name = escape(spec.name)
    body = escape(object_body_name(spec))
    return f"""<?xml version="1.0"?>
<sdf version="1.7" xmlns:drake="http://drake.mit.edu">
  <model name="{name}">
    <link name="{body}">
      <inertial>
        <pose>{com[0]:.9g} {com[1]:.9g} {com[2]:.9g} 0 0 0</pose>
        <mass>{spec.mass:.9g}</mass>
        <inertia>
          <ixx>{ixx:.9g}</ixx><iyy>{iyy:.9g}</iyy><izz>{izz:.9g}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>
        </inertia>
      </inertial>
      <visual name="visual">
        <geometry>
          <mesh><uri>{uri}</uri><scale>{s} {s} {s}</scale></mesh>
        </geometry>
      </visual>
      <collision name="collision">
        <geometry>
          <mesh><uri>{uri}</uri><scale>{s} {s} {s}</scale><drake:declare_convex/></mesh>
        </geometry>
        <drake:proximity_properties>
          <drake:mu_dynamic>{mu}</drake:mu_dynamic>
          <drake:mu_static>{mu}</drake:mu_static>
        </drake:proximity_properties>
      </collision>
    </link>
  </model>
</sdf>
"""
