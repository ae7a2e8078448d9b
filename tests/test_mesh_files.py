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


def _set(tmp_path, texture_line="map_Kd tex/skin.png", png=b"\x89PNG one"):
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
