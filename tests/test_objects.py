"""Object sets: loader validation, mesh bounds, SDF, textures and the generator."""

import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from av_drake.paths import builtin_object_set
from av_drake.spatial import look_at, viewsphere_direction
from av_drake.station.objects import (
    ObjectSet,
    ObjectSpec,
    load_object_set,
    mesh_bounds,
    object_body_name,
    object_sdf,
)
from tests._tools import load_tool

make_objects = load_tool("make_objects")

# A 0.1 x 0.2 x 0.3 m box with its origin at the bottom centre (x, y, z half sizes below).
_CUBE_HALF = (0.05, 0.1, 0.3)


def _write_cube(folder: Path, stem: str = "cube", texture: bool = True) -> Path:
    """Write a textured box OBJ (+ MTL, PNG) and return the OBJ path."""
    folder.mkdir(parents=True, exist_ok=True)
    hx, hy, hz = _CUBE_HALF
    verts = [(x, y, z) for z in (0.0, hz) for y in (-hy, hy) for x in (-hx, hx)]
    quads = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    normals = [(0, 0, -1), (0, 0, 1), (0, -1, 0), (0, 1, 0), (-1, 0, 0), (1, 0, 0)]
    lines = [f"mtllib {stem}.mtl", "usemtl m"]
    lines += [f"v {x} {y} {z}" for x, y, z in verts]
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    lines += [f"vn {a} {b} {c}" for a, b, c in normals]
    for i, q in enumerate(quads):
        lines.append("f " + " ".join(f"{v}/{k + 1}/{i + 1}" for k, v in enumerate(q)))
    (folder / f"{stem}.obj").write_text("\n".join(lines) + "\n")
    mtl = "newmtl m\nKd 1 1 1\n" + (f"map_Kd {stem}.png\n" if texture else "")
    (folder / f"{stem}.mtl").write_text(mtl)
    img = np.random.default_rng(0).integers(0, 256, (32, 32, 3), dtype=np.uint8)
    cv2.imwrite(str(folder / f"{stem}.png"), img)
    return folder / f"{stem}.obj"


def _write_set(folder: Path, text: str) -> Path:
    path = folder / "set.yaml"
    path.write_text(text)
    return path


# ----------------------------------------------------------------------------
# Built-in set
# ----------------------------------------------------------------------------


def test_builtin_set_has_twelve_objects_of_three_kinds():
    dut = load_object_set(builtin_object_set())
    assert len(dut.objects) >= 12
    assert len({o.kind for o in dut.objects}) >= 3
    assert len(set(dut.names)) == len(dut.names)
    for o in dut.objects:
        assert o.mesh.is_absolute() and o.mesh.is_file()
        assert o.mass > 0


def test_builtin_meshes_are_uv_mapped_with_a_texture():
    for spec in load_object_set(builtin_object_set()).objects:
        text = spec.mesh.read_text()
        assert "\nvt " in text and "\nvn " in text, spec.mesh
        mtllib = next(line.split()[1] for line in text.splitlines() if line.startswith("mtllib "))
        mtl = (spec.mesh.parent / mtllib).read_text()
        map_kd = next(line.split()[1] for line in mtl.splitlines() if line.startswith("map_Kd "))
        img = cv2.imread(str(spec.mesh.parent / map_kd))
        assert img is not None and img.shape[2] == 3, map_kd


def _grasp_set_path() -> Path:
    return builtin_object_set().parents[1] / "grasp_objects" / "objects.yaml"


def _assert_fits_platform(spec, min_height, max_height):
    """Origin at the bottom centre, height in range, footprint inside the 0.12 m platform."""
    lo, hi = mesh_bounds(spec)
    assert lo[2] == pytest.approx(0.0, abs=1e-9), spec.name
    assert min_height - 1e-9 <= hi[2] <= max_height + 1e-9, spec.name
    xy = np.array([[float(t) for t in line.split()[1:3]]
                   for line in spec.mesh.read_text().splitlines() if line.startswith("v ")])
    assert np.hypot(xy[:, 0], xy[:, 1]).max() * spec.scale < 0.12, spec.name


def test_builtin_objects_fit_the_platform():
    for spec in load_object_set(builtin_object_set()).objects:
        _assert_fits_platform(spec, 0.08, 0.25)
        np.testing.assert_allclose(np.add(*mesh_bounds(spec))[:2] / 2, 0.0, atol=2e-3)


def test_grasp_set_loads_and_fits_the_platform():
    dut = load_object_set(_grasp_set_path())
    assert len(dut.objects) >= 6
    for spec in dut.objects:
        # Lying flat, a racket is only a few centimetres high.
        _assert_fits_platform(spec, 0.02, 0.25)
        assert 0.05 <= spec.mass <= 1.0, spec.name
        assert "\nvn " in spec.mesh.read_text(), spec.name


def _faces(spec):
    return yaml.safe_load((spec.mesh.parent / "faces.yaml").read_text())


def _crop(spec, rect):
    atlas = cv2.imread(str(spec.mesh.with_suffix(".png")))
    x, y, w, h = rect
    return atlas[y:y + h, x:x + w]


def test_shared_panels_are_identical_and_fronts_differ():
    specs = load_object_set(builtin_object_set()).objects
    by_panel = {}
    for spec in specs:
        for region in _faces(spec)["regions"].values():
            if region["shared"] and not region["plain"]:
                by_panel.setdefault(region["shared"], []).append((spec, region["rect_px"]))
    # 2-3 feature-rich panels, each shared by several objects.
    assert 2 <= len(by_panel) <= 3
    for panel, users in by_panel.items():
        assert len(users) >= 3, panel
        first = _crop(*users[0])
        assert first.std() > 30, panel
        for spec, rect in users[1:]:
            np.testing.assert_array_equal(_crop(spec, rect), first, err_msg=f"{panel} on {spec.name}")
    # The objects' own fronts differ from each other.
    fronts = [cv2.resize(_crop(s, _faces(s)["regions"]["front"]["rect_px"]), (128, 128),
                         interpolation=cv2.INTER_AREA).astype(float) for s in specs]
    for i in range(len(fronts)):
        for j in range(i):
            assert np.abs(fronts[i] - fronts[j]).mean() > 20, (specs[i].name, specs[j].name)


# ----------------------------------------------------------------------------
# Loader
# ----------------------------------------------------------------------------


def test_user_set_with_relative_and_absolute_meshes(tmp_path):
    obj = _write_cube(tmp_path / "meshes")
    path = _write_set(
        tmp_path,
        "objects:\n"
        "  - {name: rel, mesh: meshes/cube.obj, scale: 2.0, mass: 0.5, kind: box, friction: 0.9}\n"
        f"  - {{name: abs, mesh: '{obj}'}}\n",
    )
    dut = load_object_set(path)
    assert isinstance(dut, ObjectSet)
    assert dut.path == path.resolve()
    assert dut.names == ("rel", "abs")
    rel = dut.get("rel")
    assert rel == ObjectSpec(name="rel", mesh=obj.resolve(), scale=2.0, mass=0.5, kind="box", friction=0.9)
    assert dut.get("abs").mesh == obj.resolve()
    assert dut.get("abs").scale == 1.0 and dut.get("abs").mass == 0.2


def test_numbers_in_exponent_notation_are_numbers(tmp_path):
    # PyYAML (YAML 1.1) reads `1e-3` as a string; a millimetre mesh's `scale: 1e-3` is a number.
    _write_cube(tmp_path / "meshes")
    path = _write_set(tmp_path, "objects:\n  - {name: mm, mesh: meshes/cube.obj, scale: 2e0, mass: 5E-1}\n")
    spec = load_object_set(path).get("mm")
    assert (spec.scale, spec.mass) == (2.0, 0.5)
    (tmp_path / "bad").mkdir()
    bad = _write_set(tmp_path / "bad", "objects:\n  - {name: mm, mesh: ../meshes/cube.obj, scale: 1e}\n")
    with pytest.raises(ValueError, match="scale must be a number, got '1e'"):
        load_object_set(bad)


def test_get_unknown_name_lists_known_names(tmp_path):
    _write_cube(tmp_path)
    dut = load_object_set(_write_set(tmp_path, "objects: [{name: a, mesh: cube.obj}, {name: b, mesh: cube.obj}]\n"))
    with pytest.raises(ValueError, match=r"'zebra'.*a, b"):
        dut.get("zebra")


_OK = "{name: a, mesh: cube.obj}"


@pytest.mark.parametrize(
    "text, match",
    [
        ("objects: [a, b\n", "malformed YAML"),  # unclosed flow sequence
        ("- 1\n- 2\n", "top level"),  # a list, not a mapping
        ("description: nothing\n", "missing key 'objects'"),
        ("objects: []\n", "'objects' must be a non-empty list"),
        ("objects: {a: 1}\n", "'objects' must be a non-empty list"),
        ("objects: [cube]\n", r"objects\[0\] must be a mapping"),
        ("objects: [{mesh: cube.obj}]\n", "missing required key 'name'"),
        ("objects: [{name: a}]\n", "missing required key 'mesh'"),
        (f"objects: [{_OK}, {_OK}]\n", "duplicate object name 'a'"),
        ("objects: [{name: a, mesh: cube.obj, colour: red}]\n", "unknown key 'colour'"),
        (f"objects: [{_OK}]\nextra: 1\n", "unknown top-level key 'extra'"),
        ("objects: [{name: a, mesh: nothere.obj}]\n", r"nothere\.obj does not exist"),
        ("objects: [{name: a, mesh: cube.stl}]\n", r"must be an \.obj file.*cube\.stl"),
        ("objects: [{name: 'a b', mesh: cube.obj}]\n", "name must be"),
        ("objects: [{name: '-gem', mesh: cube.obj}]\n", "beginning with a letter, digit or '_', got '-gem'"),
        ("objects: [{name: table, mesh: cube.obj}]\n", r"name 'table' is the name of a model of the scene.*ur5"),
        ("objects: [{name: occluder_panel, mesh: cube.obj}]\n", "reserved: .*occluder_panel"),
        ("objects: [{name: a, mesh: 3}]\n", "mesh must be"),
        ("objects: [{name: a, mesh: cube.obj, scale: 0}]\n", "scale must be finite and > 0, got 0"),
        ("objects: [{name: a, mesh: cube.obj, scale: -1.5}]\n", "scale must be finite and > 0"),
        ("objects: [{name: a, mesh: cube.obj, scale: .nan}]\n", "scale must be finite"),
        ("objects: [{name: a, mesh: cube.obj, mass: .inf}]\n", "mass must be finite"),
        ("objects: [{name: a, mesh: cube.obj, mass: 0.0}]\n", "mass must be finite and > 0"),
        ("objects: [{name: a, mesh: cube.obj, mass: heavy}]\n", "mass must be a number"),
        ("objects: [{name: a, mesh: cube.obj, friction: -0.1}]\n", "friction must be finite"),
    ],
)
def test_loader_rejects_bad_sets(tmp_path, text, match):
    _write_cube(tmp_path)
    (tmp_path / "cube.stl").write_text("solid x\nendsolid x\n")
    path = _write_set(tmp_path, text)
    with pytest.raises(ValueError, match=match) as info:
        load_object_set(path)
    assert str(path.resolve()) in str(info.value)


def test_loader_rejects_missing_file(tmp_path):
    path = tmp_path / "absent.yaml"
    with pytest.raises(ValueError, match=r"absent\.yaml: cannot read"):
        load_object_set(path)


# ----------------------------------------------------------------------------
# Bounds and SDF
# ----------------------------------------------------------------------------


def test_mesh_bounds_of_a_known_box(tmp_path):
    obj = _write_cube(tmp_path)
    hx, hy, hz = _CUBE_HALF
    lo, hi = mesh_bounds(ObjectSpec(name="c", mesh=obj))
    np.testing.assert_allclose(lo, [-hx, -hy, 0.0])
    np.testing.assert_allclose(hi, [hx, hy, hz])
    lo, hi = mesh_bounds(ObjectSpec(name="c", mesh=obj, scale=0.5))
    np.testing.assert_allclose(hi - lo, [hx, hy, 0.5 * hz])


def test_mesh_bounds_without_vertices(tmp_path):
    obj = tmp_path / "empty.obj"
    obj.write_text("# nothing here\nvt 0 0\n")
    with pytest.raises(ValueError, match=r"empty\.obj: no 'v' vertex lines"):
        mesh_bounds(ObjectSpec(name="e", mesh=obj))


@pytest.mark.parametrize("line", ["v 1 2 abc", "v 1 2"])
def test_mesh_bounds_name_a_malformed_vertex_line(tmp_path, line):
    obj = tmp_path / "bad.obj"
    obj.write_text(f"v 0 0 0\n{line}\n")
    with pytest.raises(ValueError, match=rf"bad\.obj, line 2: malformed vertex line '{line}'"):
        mesh_bounds(ObjectSpec(name="b", mesh=obj))


def test_object_sdf_parses_with_mass_com_and_inertia(tmp_path):
    from pydrake.geometry import Role, SceneGraph
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    spec = ObjectSpec(name="my_cube", mesh=_write_cube(tmp_path), scale=2.0, mass=0.3)
    plant = MultibodyPlant(0.0)
    sg = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(sg)
    (instance,) = Parser(plant).AddModelsFromString(object_sdf(spec), "sdf")
    plant.Finalize()
    assert plant.GetModelInstanceName(instance) == "my_cube"
    body = plant.GetBodyByName(object_body_name(spec), instance)
    assert body.name() == "my_cube_body"
    assert body.default_mass() == pytest.approx(0.3)
    # Scaled box: 0.2 x 0.4 x 0.6 m, centre of mass at half height.
    sx, sy, sz = 2 * 2 * _CUBE_HALF[0], 2 * 2 * _CUBE_HALF[1], 2 * _CUBE_HALF[2]
    np.testing.assert_allclose(body.default_com(), [0, 0, sz / 2], atol=1e-9)
    # Solid box about its centre, shifted to the body origin (parallel axis, COM at z = sz / 2).
    expected = 0.3 / 12 * np.array([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])
    expected += 0.3 * (sz / 2) ** 2 * np.array([1.0, 1.0, 0.0])
    np.testing.assert_allclose(np.diag(body.default_rotational_inertia().CopyToFullMatrix3()), expected,
                               rtol=1e-6)
    inspector = sg.model_inspector()
    for role in (Role.kProximity, Role.kIllustration):
        assert len(inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), role)) == 1
    (gid,) = plant.GetCollisionGeometriesForBody(body)
    assert type(inspector.GetShape(gid)).__name__ == "Convex"


# ----------------------------------------------------------------------------
# Rendering
# ----------------------------------------------------------------------------


def _render(spec, azimuth, elevation, radius=0.3):
    """Colour (H, W, 3) and object mask (H, W) of ``spec`` seen from the viewsphere."""
    from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange, DepthRenderCamera,
                                  MakeRenderEngineVtk, RenderCameraCore, RenderEngineVtkParams, RenderLabel)
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import CameraInfo, RgbdSensor

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModelsFromString(object_sdf(spec), "sdf")
    plant.Finalize()
    sg.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    core = RenderCameraCore("vtk", CameraInfo(240, 240, math.radians(45)), ClippingRange(0.01, 5.0),
                            RigidTransform())
    lo, hi = mesh_bounds(spec)
    c = 0.5 * (lo + hi)
    X_WC = look_at(c + radius * viewsphere_direction(azimuth, elevation), c)
    cam = builder.AddSystem(RgbdSensor(parent_id=sg.world_frame_id(), X_PB=X_WC,
                                       color_camera=ColorRenderCamera(core, False),
                                       depth_camera=DepthRenderCamera(core, DepthRange(0.02, 5.0))))
    builder.Connect(sg.get_query_output_port(), cam.query_object_input_port())
    diagram = builder.Build()
    ctx = cam.GetMyContextFromRoot(diagram.CreateDefaultContext())
    rgb = cam.color_image_output_port().Eval(ctx).data[..., :3].astype(float)
    label = cam.label_image_output_port().Eval(ctx).data[..., 0]
    return rgb, label != int(RenderLabel.kEmpty)


def test_texture_renders_in_vtk_camera(tmp_path):
    spec = next(s for s in load_object_set(builtin_object_set()).objects if s.kind == "box")
    # Front (normal +x) seen from 0.3 m.
    rgb, mask = _render(spec, 0.0, math.radians(15))
    assert mask.sum() > 2000
    textured = rgb[mask].std(axis=0).mean()
    # The same mesh with a material that has no texture map: only shading varies.
    plain_dir = tmp_path / spec.name
    plain_dir.mkdir()
    shutil.copy(spec.mesh, plain_dir / spec.mesh.name)
    (plain_dir / spec.mesh.with_suffix(".mtl").name).write_text(f"newmtl {spec.name}\nKd 0.8 0.8 0.8\n")
    plain = ObjectSpec(name=spec.name, mesh=plain_dir / spec.mesh.name)
    rgb0, mask0 = _render(plain, 0.0, math.radians(15))
    np.testing.assert_array_equal(mask0, mask)
    untextured = rgb0[mask0].std(axis=0).mean()
    assert textured > 40
    assert textured > 4 * untextured


# ----------------------------------------------------------------------------
# Generator
# ----------------------------------------------------------------------------


def _tree_bytes(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_make_object_is_deterministic_per_kind(tmp_path):
    for kind in make_objects.KINDS:
        a = make_objects.make_object(kind, f"thing_{kind}", 7, tmp_path / "a")
        b = make_objects.make_object(kind, f"thing_{kind}", 7, tmp_path / "b")
        c = make_objects.make_object(kind, f"thing_{kind}", 8, tmp_path / "c")
        assert a == b == c
        stem = f"thing_{kind}/thing_{kind}"
        assert (tmp_path / "a" / f"{stem}.png").read_bytes() != (tmp_path / "c" / f"{stem}.png").read_bytes()
    assert _tree_bytes(tmp_path / "a") == _tree_bytes(tmp_path / "b")
    # The generated objects form a loadable set.
    entries = [{"name": f"thing_{k}", "mesh": f"thing_{k}/thing_{k}.obj"} for k in make_objects.KINDS]
    (tmp_path / "a" / "set.yaml").write_text(yaml.safe_dump({"objects": entries}))
    assert load_object_set(tmp_path / "a" / "set.yaml").names == tuple(e["name"] for e in entries)


def test_make_object_rejects_unknown_kind(tmp_path):
    with pytest.raises(ValueError, match="'sphere'"):
        make_objects.make_object("sphere", "ball", 0, tmp_path)


def test_committed_library_matches_generator(tmp_path):
    # The committed models/objects must be exactly what the seeded generator writes.
    committed = builtin_object_set().parent
    seed_line = committed.joinpath("objects.yaml").read_text().splitlines()[0]
    seed = int(seed_line.split("--seed")[1].split(";")[0])
    assert make_objects.main(["--seed", str(seed), "--out", str(tmp_path / "textured")]) == 0
    assert _tree_bytes(tmp_path / "textured") == _tree_bytes(committed)
    assert make_objects.main(["--set", "grasp", "--out", str(tmp_path / "grasp")]) == 0
    assert _tree_bytes(tmp_path / "grasp") == _tree_bytes(_grasp_set_path().parent)


def test_generator_only_subset_and_unknown_name(tmp_path):
    name = make_objects.CATALOGUE[0][1]
    assert make_objects.main(["--out", str(tmp_path), "--only", name]) == 0
    assert load_object_set(tmp_path / "objects.yaml").names == (name,)
    with pytest.raises(SystemExit):
        make_objects.main(["--out", str(tmp_path), "--only", "no_such_object"])
    with pytest.raises(SystemExit):  # --count is the distinct set's: refused, not ignored
        make_objects.main(["--out", str(tmp_path / "c"), "--count", "3"])
    assert not (tmp_path / "c").exists()


def test_generator_never_overwrites_a_set_without_force(tmp_path, capsys):
    """--out is required (no default that rewrites the built-in set); a folder that holds a
    set is refused, files unchanged; --force replaces it and removes the old objects' folders;
    the header records --only, so it is the command that makes the set again."""
    first, second = make_objects.CATALOGUE[0][1], make_objects.CATALOGUE[1][1]
    with pytest.raises(SystemExit):
        make_objects.main(["--seed", "5"])
    assert "--out" in capsys.readouterr().err
    out = tmp_path / "set"
    assert make_objects.main(["--out", str(out), "--only", first]) == 0
    header = (out / "objects.yaml").read_text().splitlines()[0]
    assert header == f"# Object set, generated by tools/make_objects.py --seed 0 --only {first}; do not edit by hand."
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(SystemExit):
        make_objects.main(["--out", str(out), "--only", second])
    assert "already holds an object set" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    (out / "notes.txt").write_text("mine")
    assert make_objects.main(["--out", str(out), "--only", second, "--force"]) == 0
    assert load_object_set(out / "objects.yaml").names == (second,)
    assert not (out / first).exists() and (out / "notes.txt").read_text() == "mine"
    with pytest.raises(SystemExit):
        make_objects.main(["--out", str(tmp_path / "x"), "--only", "no_such_object"])
    assert first in capsys.readouterr().err  # the error lists the catalogue
    with pytest.raises(SystemExit):
        make_objects.main(["--set", "distinct", "--out", str(tmp_path / "d"), "--only", first])
    with pytest.raises(SystemExit):  # a bad --count is refused before --force removes the old set
        make_objects.main(["--set", "distinct", "--count", "1", "--out", str(out), "--force"])
    assert load_object_set(out / "objects.yaml").names == (second,)


@pytest.mark.parametrize("kind", ["cylinder", "bottle"])
def test_distinct_lathe_objects_have_artwork_on_every_side(kind, tmp_path):
    from av_drake.object_learning.learning_protocol import shows_only_shared

    manifests = {}
    for distinct in (False, True):
        make_objects.make_object(kind, f"o_{kind}", 3, tmp_path / str(distinct), distinct=distinct)
        manifests[distinct] = yaml.safe_load((tmp_path / str(distinct) / f"o_{kind}" / "faces.yaml").read_text())
    m = manifests[True]
    ends = {f["region"]: f["normal"] for f in m["faces"] if "normal" in f}
    assert ends["top"] == [0, 0, 1] and ends["bottom"] == [0, 0, -1]
    assert (kind == "bottle") == ("shoulder" in ends)
    atlas = cv2.imread(str(tmp_path / "True" / f"o_{kind}" / f"o_{kind}.png"))
    for region in ends:
        info = m["regions"][region]
        assert not info["plain"] and info["shared"] is None
        x, y, w, h = info["rect_px"]
        assert atlas[y:y + h, x:x + w].std() > 10.0  # artwork, not a flat colour
    for v in ([0, 0, 1], [0, 0, -1]):  # end-on: only the distinct object shows a face of its own
        assert not shows_only_shared(m, v)
        assert shows_only_shared(manifests[False], v)
    # the end discs are in the mesh: texture coordinates inside the top region's rectangle
    obj = (tmp_path / "True" / f"o_{kind}" / f"o_{kind}.obj").read_text().splitlines()
    vts = np.array([[float(t) for t in ln.split()[1:3]] for ln in obj if ln.startswith("vt ")])
    x, y, w, h = m["regions"]["top"]["rect_px"]
    H, W = atlas.shape[:2]
    inside = ((vts[:, 0] * W > x) & (vts[:, 0] * W < x + w) & ((1 - vts[:, 1]) * H > y) & ((1 - vts[:, 1]) * H < y + h))
    assert inside.sum() > 10


def test_a_key_given_twice_is_refused_naming_it(tmp_path):
    # PyYAML keeps the last of two equal keys without a word; a typo'd duplicate meant a silent change.
    _write_cube(tmp_path / "meshes")
    path = _write_set(tmp_path, "objects:\n  - {name: a, name: b, mesh: meshes/cube.obj}\n")
    with pytest.raises(ValueError, match="malformed YAML .key 'name' appears twice in one mapping"):
        load_object_set(path)
