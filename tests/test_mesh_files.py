"""What an object's mesh reads (its materials and textures), and the set digest over them."""

import pytest

from av_drake.recognition.training import object_set_digest
from av_drake.station.objects import load_object_set, mesh_files

OBJ = """mtllib cube.mtl
v 0 0 0
v 0.05 0 0
v 0 0.05 0
v 0 0 0.05
vt 0 0
vt 1 0
vt 0 1
vn 0 0 1
usemtl skin
f 1/1/1 2/2/1 3/3/1
f 1/1/1 2/2/1 4/3/1
"""


def _png() -> bytes:
    """A real 2 x 2 opaque PNG (the object-set warnings read the textures)."""
    import cv2
    import numpy as np

    return cv2.imencode(".png", np.full((2, 2, 3), 200, np.uint8))[1].tobytes()


def _set(tmp_path, texture_line="map_Kd tex/skin.png", png=None):
    png = _png() if png is None else png
    folder = tmp_path / "cube"
    (folder / "tex").mkdir(parents=True, exist_ok=True)
    (folder / "cube.obj").write_text(OBJ)
    (folder / "cube.mtl").write_text(f"newmtl skin\nKd 1 1 1\n{texture_line}\n")
    (folder / "tex" / "skin.png").write_bytes(png)
    path = tmp_path / "set.yaml"
    path.write_text("objects:\n  - {name: cube, mesh: cube/cube.obj}\n  - {name: cube_b, mesh: cube/cube.obj}\n")
    return path


def test_mesh_files_follow_mtllib_and_texture_maps(tmp_path):
    path = _set(tmp_path, texture_line="map_Kd -s 1 1 1 tex/skin.png")
    (spec, _) = load_object_set(path)
    assert [f.relative_to(tmp_path).as_posix() for f in mesh_files(spec.mesh)] == ["cube/cube.mtl",
                                                                                 "cube/tex/skin.png"]


@pytest.mark.parametrize("texture_line, needle", [("map_Kd tex/missing.png", "missing.png"),
                                                   ("map_Bump bumps/b.png", "b.png")])
def test_a_missing_texture_is_an_error_naming_it(tmp_path, texture_line, needle):
    path = _set(tmp_path, texture_line=texture_line)
    with pytest.raises(ValueError, match=needle) as e:
        load_object_set(path)
    assert "cube" in str(e.value)


def test_digest_sees_a_texture_in_a_subfolder(tmp_path):
    path = _set(tmp_path)
    before = object_set_digest(path)
    assert object_set_digest(path) == before
    (tmp_path / "cube" / "tex" / "skin.png").write_bytes(b"\x89PNG two")
    assert object_set_digest(path) != before


def test_warnings_name_twins_unit_slips_and_an_off_centre_origin(tmp_path):
    from av_drake.paths import builtin_object_set
    from av_drake.station.objects import object_set_warnings

    from av_drake.grasping.params import GraspingParams
    from av_drake.paths import default_grasp_object_set
    from av_drake.recognition.loop import RecognitionParams
    from av_drake.station.scenario import CameraParams

    assert object_set_warnings(load_object_set(builtin_object_set())) == []
    assert object_set_warnings(load_object_set(default_grasp_object_set())) == []
    # The field-of-view warning's defaults are the cells' own.
    import inspect
    defaults = {k: v.default for k, v in inspect.signature(object_set_warnings).parameters.items()}
    assert defaults["radius"] == GraspingParams().radius == RecognitionParams().radius
    assert defaults["fov_y_deg"] == CameraParams().fov_y_deg
    path = _set(tmp_path)  # cube and cube_b: one mesh, one scale; 5 cm, bottom corner at the origin
    (twins,) = [w for w in object_set_warnings(load_object_set(path)) if "same mesh" in w]
    assert "cube and cube_b" in twins
    path.write_text("objects:\n  - {name: tiny, mesh: cube/cube.obj, scale: 0.01}\n"
                    "  - {name: huge, mesh: cube/cube.obj, scale: 20}\n")
    warnings = object_set_warnings(load_object_set(path))
    assert any(w.startswith("tiny is 0.0005 x") and "contact solve fail" in w for w in warnings)
    assert any(w.startswith("huge is 1 x") for w in warnings)
    # 0.4 m: plausible, but more than the camera sees at the cells' radius.
    path.write_text("objects:\n  - {name: big, mesh: cube/cube.obj, scale: 8}\n")
    (w,) = [w for w in object_set_warnings(load_object_set(path)) if "across" in w]
    assert w.startswith("big is 0.400 m across, more than the 0.29 m the camera sees"), w
    assert not [w for w in object_set_warnings(load_object_set(path), radius=1.0) if "across" in w]
    centred = tmp_path / "cube" / "cube.obj"
    centred.write_text(OBJ.replace("v 0 0 0\n", "v 0 0 -0.05\n"))
    path.write_text("objects:\n  - {name: sunk, mesh: cube/cube.obj}\n")
    (w,) = [w for w in object_set_warnings(load_object_set(path)) if "one object only" not in w]
    assert w.startswith("sunk: the mesh's bottom centre") and "-0.050" in w


def test_a_runs_warnings_use_its_scenario_camera_and_radius(tmp_path, capsys):
    """A single run warns of an object the camera cuts with the run's own field of view and
    viewsphere radius (0.4 m: cut at 45 deg and 0.35 m, seen whole at 70 deg or 0.6 m)."""
    from av_drake.experiment_common import warn_about_object, warn_about_objects
    from av_drake.station.scenario import CameraParams, Scenario

    path = _set(tmp_path)
    path.write_text("objects:\n  - {name: big, mesh: cube/cube.obj, scale: 8}\n"
                    "  - {name: other, mesh: cube/cube.obj, scale: 2}\n")
    for camera, radius, cut in ((CameraParams(), 0.35, True), (CameraParams(fov_y_deg=70.0), 0.35, False),
                                (CameraParams(), 0.6, False)):
        assert warn_about_object(Scenario(object_set=str(path), object="big", camera=camera), radius) == "big"
        assert ("big is 0.400 m across" in capsys.readouterr().err) == cut
    warn_about_objects(path, ["other"], radius=0.35, fov_y_deg=45.0)  # only the objects named
    assert "big is" not in capsys.readouterr().err
    warn_about_objects(path, None, radius=0.35, fov_y_deg=45.0)
    assert "big is 0.400 m across, more than the 0.29 m" in capsys.readouterr().err


def test_check_objects_prints_nothing_before_a_bad_mesh(tmp_path, capsys):
    from av_drake import cli

    path = _set(tmp_path)
    (tmp_path / "cube" / "cube.obj").write_text("mtllib cube.mtl\n")  # no vertices
    with pytest.raises(SystemExit):
        cli.main(["check-objects", str(path)])
    out = capsys.readouterr()
    assert "objects" not in out.out and "no 'v' vertex lines" in out.err
    _set(tmp_path)
    assert cli.main(["check-objects", str(path)]) == 0
    out = capsys.readouterr()
    assert "2 objects" in out.out and "warning: cube and cube_b" in out.err


def test_check_objects_warns_that_one_object_trains_no_recognizer(tmp_path, capsys):
    from av_drake import cli

    path = _set(tmp_path)
    path.write_text("objects:\n  - {name: cube, mesh: cube/cube.obj}\n")
    assert cli.main(["check-objects", str(path)]) == 0
    out = capsys.readouterr()
    assert "1 object" in out.out and "warning: one object only (cube)" in out.err


def test_a_jpeg_texture_is_refused_naming_it(tmp_path):
    """RenderEngineVtk reads PNG textures only: a JPEG would leave the object out of every image."""
    path = _set(tmp_path, texture_line="map_Kd tex/skin.jpg")
    (tmp_path / "cube" / "tex" / "skin.jpg").write_bytes(b"\xff\xd8\xff\xe0 jpeg")
    with pytest.raises(ValueError, match=r"map_Kd names 'tex/skin.jpg', which is not a PNG file"):
        load_object_set(path)
    # A PNG under another name is fine (the bytes decide, not the suffix).
    (tmp_path / "cube" / "tex" / "skin.jpg").write_bytes(b"\x89PNG\r\n\x1a\n rest")
    assert len(load_object_set(path)) == 2


def test_an_obj_without_normals_is_refused_at_load(tmp_path):
    path = _set(tmp_path)
    (tmp_path / "cube" / "cube.obj").write_text(OBJ.replace("vn 0 0 1\n", "").replace("/1\n", "\n"))
    with pytest.raises(ValueError, match=r"cube\.obj has no 'vn' normals"):
        load_object_set(path)


def test_notes_and_hidden_files_beside_a_mesh_leave_the_digest(tmp_path):
    path = _set(tmp_path)
    before = object_set_digest(path)
    for name in ("notes.txt", ".DS_Store", "cube.obj.swp", "run.log"):
        (tmp_path / "cube" / name).write_text("not a model file")
    assert object_set_digest(path) == before
    (tmp_path / "cube" / "faces.yaml").write_text("a: 1\n")  # a YAML beside a mesh may describe it
    assert object_set_digest(path) != before


def test_a_run_prints_the_warnings_about_its_own_object(tmp_path, capsys):
    """recognize and grasp show an object's warnings too (not only check-objects), and only
    those about the run's object."""
    from av_drake.experiment_common import warn_about_object
    from av_drake.station.scenario import Scenario

    path = _set(tmp_path)
    (tmp_path / "cube" / "cube.obj").write_text(OBJ.replace("v 0 0 0\n", "v 0 0 -0.05\n"))
    path.write_text("objects:\n  - {name: sunk, mesh: cube/cube.obj}\n"
                    "  - {name: huge, mesh: cube/cube.obj, scale: 20}\n")
    warn_about_object(Scenario(object_set=str(path), object="sunk"), 0.35)
    err = capsys.readouterr().err
    assert "warning: sunk: the mesh's bottom centre" in err and "huge" not in err
    warn_about_object(Scenario(object_set=str(path), object="huge"), 0.35)
    err = capsys.readouterr().err
    assert "warning: huge is 1 x" in err and "sunk" not in err


@pytest.mark.parametrize("command, stub", [("recognize", "av_drake.recognition.cli.ensure_recognizer"),
                                           ("grasp", "av_drake.grasping.cli.run_grasping")])
def test_recognize_and_grasp_print_them_before_running(tmp_path, capsys, monkeypatch, command, stub):
    from av_drake import cli

    class Stop(Exception):
        pass

    def stop(*args, **kwargs):
        raise Stop

    path = _set(tmp_path)
    (tmp_path / "cube" / "cube.obj").write_text(OBJ.replace("v 0 0 0\n", "v 0 0 -0.05\n"))
    path.write_text("objects:\n  - {name: sunk, mesh: cube/cube.obj}\n  - {name: other, mesh: cube/cube.obj, "
                    "scale: 2}\n")
    monkeypatch.setattr(stub, stop)
    with pytest.raises(Stop):
        cli.main([command, "--objects", str(path), "--object", "sunk", "--out", str(tmp_path / "run")])
    assert "warning: sunk: the mesh's bottom centre" in capsys.readouterr().err


def test_an_object_wider_than_the_gripper_takes_is_named_for_grasping_only(tmp_path, capsys, monkeypatch):
    """The narrowest width is along a hull facet's normal: the test mesh's corner tetrahedron
    (legs 5 cm) is 5 / sqrt(3) cm wide across its slanted face, narrower than along any axis.
    Wider than the open fingers (max_opening + pregrasp_margin = 0.115 m, "wide"): no grasp at
    all; between that and max_opening (0.085 m, the widest pair of image-measured contacts,
    "middle", 0.0924 m): flat parallel faces are refused, a round outline's chord is not."""
    import math

    from av_drake import cli
    from av_drake.grasping.params import GraspingParams
    from av_drake.station.objects import grasp_width_warnings, min_width, object_set_warnings

    params = GraspingParams()
    assert params.approach_opening == pytest.approx(params.max_opening + params.pregrasp_margin) == pytest.approx(0.115)
    path = _set(tmp_path)
    path.write_text("objects:\n  - {name: small, mesh: cube/cube.obj, scale: 2}\n"
                    "  - {name: middle, mesh: cube/cube.obj, scale: 3.2}\n"
                    "  - {name: wide, mesh: cube/cube.obj, scale: 5}\n")
    small, middle, wide = load_object_set(path)
    assert min_width(small) == pytest.approx(0.1 / math.sqrt(3))
    assert params.max_opening < min_width(middle) < params.approach_opening
    assert min_width(wide) == pytest.approx(0.25 / math.sqrt(3))  # 0.144 m > the open fingers' 0.115 m
    (warning,) = grasp_width_warnings(load_object_set(path), params.approach_opening)  # max_opening not checked
    assert warning.startswith("wide is 0.144 m wide at its narrowest") and "0.115 m" in warning
    wide_warning, middle_warning = grasp_width_warnings(load_object_set(path), params.approach_opening,
                                                        params.max_opening)[::-1]
    assert wide_warning == warning
    assert middle_warning.startswith("middle is 0.0924 m wide at its narrowest, more than the widest grasp (0.085 m")
    assert "flat parallel faces are refused" in middle_warning
    assert not any("narrowest" in w for w in object_set_warnings(load_object_set(path)))  # recognition: silent
    assert cli.main(["check-objects", str(path)]) == 0
    err = capsys.readouterr().err
    assert "warning: wide is 0.144 m wide" in err and "warning: middle is 0.0924 m wide" in err
    assert "small is" not in err

    class Stop(Exception):
        pass

    def stop(*args, **kwargs):
        raise Stop

    monkeypatch.setattr("av_drake.grasping.cli.run_grasping", stop)
    for name, warned in (("wide", True), ("middle", True), ("small", False)):
        with pytest.raises(Stop):
            cli.main(["grasp", "--objects", str(path), "--object", name, "--out", str(tmp_path / name)])
        assert (f"warning: {name} is 0." in capsys.readouterr().err) == warned
    monkeypatch.setattr("av_drake.grasping.cli.run_grasp_protocol", stop)
    with pytest.raises(Stop):
        cli.main(["experiments", "grasping", "--objects", str(path), "--out", str(tmp_path / "protocol")])
    err = capsys.readouterr().err
    assert "warning: wide is 0.144 m wide" in err
    assert "warning: wide: the mesh's bottom centre" in err  # the set's other warnings too (here: the origin)


def test_warnings_name_a_transparent_or_16_bit_texture(tmp_path):
    import cv2
    import numpy as np

    from av_drake.station.objects import object_set_warnings

    path = _set(tmp_path)
    texture = [f for f in mesh_files(tmp_path / "cube" / "cube.obj") if f.suffix == ".png"][0]
    assert not [w for w in object_set_warnings(load_object_set(path)) if "texture" in w]
    rgba = np.full((8, 8, 4), 255, np.uint8)
    rgba[..., 3] = 128
    cv2.imwrite(str(texture), rgba)
    assert any(w.startswith(f"cube: its texture {texture.name} is partly transparent")
               for w in object_set_warnings(load_object_set(path)))
    cv2.imwrite(str(texture), np.full((8, 8, 3), 40000, np.uint16))
    assert any("16 bits per channel" in w for w in object_set_warnings(load_object_set(path)))


def test_a_texture_name_with_spaces_is_read_to_the_end_of_the_line(tmp_path):
    # Drake's OBJ reader takes the rest of the line as the name: `map_Kd tex/my skin.png` is one
    # file, not `skin.png` (which exists here too, and must not be the one checked and digested).
    path = _set(tmp_path, texture_line="map_Kd -s 1 1 1 tex/my skin.png")
    (tmp_path / "cube" / "tex" / "my skin.png").write_bytes(_png())
    (spec, _) = load_object_set(path)
    assert [f.name for f in mesh_files(spec.mesh)] == ["cube.mtl", "my skin.png"]
    (tmp_path / "cube" / "tex" / "my skin.png").unlink()
    with pytest.raises(ValueError, match="names .kin.png."):  # neither tail is a file: the last word named
        load_object_set(_set(tmp_path / "again", texture_line="map_Kd tex/my kin.png"))


def test_a_texture_is_read_beside_the_obj_even_when_its_material_is_elsewhere(tmp_path):
    # Drake's renderer reads `map_Kd tex.png` of `mtllib ../mtl/cube.mtl` as <obj folder>/tex.png
    # (checked by a render): a texture beside such a material is refused, naming where it must be.
    (tmp_path / "obj").mkdir()
    (tmp_path / "mtl").mkdir()
    (tmp_path / "obj" / "cube.obj").write_text(OBJ.replace("mtllib cube.mtl", "mtllib ../mtl/cube.mtl"))
    (tmp_path / "mtl" / "cube.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd tex.png\n")
    (tmp_path / "mtl" / "tex.png").write_bytes(_png())
    path = tmp_path / "set.yaml"
    path.write_text("objects:\n  - {name: cube, mesh: obj/cube.obj}\n")
    with pytest.raises(ValueError, match=r"beside the material.*relative to the OBJ's folder") as e:
        load_object_set(path)
    assert str(tmp_path / "obj" / "tex.png") in str(e.value)
    (tmp_path / "mtl" / "tex.png").rename(tmp_path / "obj" / "tex.png")
    (spec,) = load_object_set(path)
    assert [f.name for f in mesh_files(spec.mesh)] == ["cube.mtl", "tex.png"]
    assert mesh_files(spec.mesh)[1].parent == (tmp_path / "obj").resolve()


@pytest.mark.parametrize("obj, needle", [
    ("v 0 0 0\nvn 0 0 1\n", "no 'f' face lines"),                                        # a point, no faces
    (OBJ.replace("v 0 0 0.05", "v 0.05 0.05 0"), "is flat: its vertices span 0 m along z"),  # a plane
])
def test_a_mesh_without_faces_or_volume_is_refused_at_load(tmp_path, obj, needle):
    # Before, `check-objects` passed both; a grasp then failed deep in the run, and a flat object
    # gave an empty silhouette.
    path = _set(tmp_path)
    (tmp_path / "cube" / "cube.obj").write_text(obj)
    with pytest.raises(ValueError, match=needle):
        load_object_set(path)


def _prism_obj(polygon, height: float) -> str:
    """A closed OBJ: the vertical prism over ``polygon`` (counter-clockwise, star-shaped from
    its first vertex), caps fanned from it."""
    n = len(polygon)
    lines = [f"v {x:g} {y:g} {z:g}" for z in (0.0, height) for x, y in polygon] + ["vn 0 0 1"]
    faces = [(0, k + 1, k) for k in range(1, n - 1)] + [(n, n + k, n + k + 1) for k in range(1, n - 1)]
    for k in range(n):
        j = (k + 1) % n
        faces += [(k, j, n + j), (k, n + j, n + k)]
    return "\n".join(lines + [" ".join(["f"] + [f"{i + 1}//1" for i in f]) for f in faces]) + "\n"


def test_a_collision_shape_filled_where_the_object_is_concave_is_named_for_grasping(tmp_path, capsys):
    """The grasping cell's collision shape is the convex hull of each horizontal slab (the bottom
    one in columns): an L-shaped prism (legs 6 cm, 2 cm thick, 10 cm tall) is 1 - 20 / 28 = 29%
    empty in each whole slab (the hull cuts the inner corner), a little less in the bottom one;
    a box is not; a flipped face or an open surface has no volume to compare (None)."""
    from av_drake import cli
    from av_drake.station.grasp_collision import COLLISION_FILL_WARN, collision_fill, collision_fill_warnings
    from av_drake.station.grasp_station import GraspStationParams

    a, t = 0.06, 0.02
    shapes = {"ell": [(0, 0), (a, 0), (a, t), (t, t), (t, a), (0, a)], "block": [(0, 0), (a, 0), (a, t), (0, t)]}
    entries = []
    for name, polygon in shapes.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / f"{name}.obj").write_text(_prism_obj([(x - a / 2, y - a / 2) for x, y in polygon], 0.1))
        entries.append(f"  - {{name: {name}, mesh: {name}/{name}.obj}}\n")
    path = tmp_path / "set.yaml"
    path.write_text("objects:\n" + "".join(entries))
    ell, block = load_object_set(path)
    station = GraspStationParams()
    slab, tile = station.collision_slab, station.support_tile
    whole_slab = 1 - (2 * a * t - t * t) / (a * a - (a - t) ** 2 / 2)  # 0.29
    assert collision_fill(ell, 0.0) == pytest.approx(whole_slab)  # one hull
    assert collision_fill(ell, slab) == pytest.approx(whole_slab)  # slabs, none in columns
    assert COLLISION_FILL_WARN < collision_fill(ell, slab, tile) < whole_slab  # the physics' pieces
    assert collision_fill(block, slab, tile) == pytest.approx(0.0, abs=1e-9)
    (warning,) = collision_fill_warnings(load_object_set(path), slab, tile)
    assert warning.startswith("ell: the grasping cell's collision shape") and "% empty" in warning
    assert cli.main(["check-objects", str(path)]) == 0
    assert "warning: ell: the grasping cell's collision shape" in capsys.readouterr().err
    text = (tmp_path / "block" / "block.obj").read_text()
    first_face = next(line for line in text.splitlines() if line.startswith("f "))
    flipped = "f " + " ".join(reversed(first_face.split()[1:]))
    (tmp_path / "block" / "block.obj").write_text(text.replace(first_face, flipped))
    assert collision_fill(load_object_set(path).get("block"), slab, tile) is None  # inconsistent winding
    (tmp_path / "ell" / "ell.obj").write_text(OBJ.replace("mtllib cube.mtl\n", "").replace("usemtl skin\n", ""))
    assert collision_fill(load_object_set(path).get("ell"), slab, tile) is None  # two triangles: not closed
    (tmp_path / "ell" / "ell.obj").write_text(text.replace(first_face, "f 1//1 2//1 99//1"))
    with pytest.raises(SystemExit):  # a face naming a vertex the mesh lacks: an error, not a traceback
        cli.main(["check-objects", str(path)])
    assert "names a vertex it does not have" in capsys.readouterr().err


def test_an_mtllib_file_name_with_a_space_is_explained(tmp_path):
    """OBJ's mtllib separates names by spaces: `mtllib big drum.mtl` names 'big' and 'drum.mtl';
    when the joined name is a file, the error says to rename it."""
    path = _set(tmp_path)
    (tmp_path / "cube" / "big drum.mtl").write_text("newmtl skin\nKd 1 1 1\n")
    (tmp_path / "cube" / "cube.obj").write_text(OBJ.replace("mtllib cube.mtl", "mtllib big drum.mtl"))
    with pytest.raises(ValueError, match="the file 'big drum.mtl' exists: mtllib separates file names by spaces"):
        load_object_set(path)
