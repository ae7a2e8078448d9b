"""Training the recognizer on rendered views of a small subset of the built-in object set.

Objects are picked by kind from the set's YAML (two boxes, which share their side panels,
and one object of another kind), never by name.  Which box faces are distinctive and which
are shared is read from the ``faces.yaml`` manifest that tools/make_objects.py writes beside
each mesh.
"""

import argparse
import json
import shutil

import numpy as np
import pytest
import yaml

from av_drake.recognition.training import (
    PLOT_FILE,
    REPORT_FILE,
    ViewSampling,
    add_arguments,
    object_set_digest,
    run,
    train_recognizer,
)
from av_drake.paths import builtin_object_set
from av_drake.perception.bag_of_features import BagOfFeatures, BagOfFeaturesParams
from av_drake.station.objects import load_object_set

SAMPLING = ViewSampling(width=160, height=120, n_platform_angles=2, elevation_range_deg=(0.0, 60.0))
PARAMS = BagOfFeaturesParams(vocabulary_size=60)


def pick_objects():
    """Two boxes and one object of another kind, in file order."""
    specs = list(load_object_set(builtin_object_set()))
    boxes = [s.name for s in specs if s.kind == "box"][:2]
    other = [s.name for s in specs if s.kind != "box"][:1]
    assert len(boxes) == 2 and len(other) == 1, "built-in set needs two boxes and another kind"
    return boxes + other


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("recognizer")
    names = pick_objects()
    report = train_recognizer(
        builtin_object_set(), out, n_train=24, n_calib=10, n_test=12, seed=1, sampling=SAMPLING,
        params=PARAMS, objects=names, plot_azimuths=8, plot_elevations=2, progress=False,
    )
    return report, names


def test_held_out_accuracy_far_above_chance(trained):
    report, names = trained
    assert report.accuracy >= 0.7  # chance 1/3
    assert report.confusion.sum() == 12 * len(names)
    assert np.trace(report.confusion) / report.confusion.sum() == pytest.approx(report.accuracy)


def test_outputs_written_and_model_loads(trained):
    report, names = trained
    model = BagOfFeatures.load(report.model_dir)
    assert model.class_names == names
    meta = model.metadata
    assert meta["objects"] == names
    assert meta["object_set"] == str(builtin_object_set().resolve())
    assert meta["object_set_sha256"] == object_set_digest(builtin_object_set())
    assert meta["training"]["width"] == 160 and meta["training"]["seed"] == 1
    assert model.params.working_width == 160 and model.params.seed == 1
    saved = json.loads((report.model_dir / REPORT_FILE).read_text())
    assert saved["accuracy"] == pytest.approx(report.accuracy)
    png = (report.model_dir / PLOT_FILE).read_bytes()
    assert report.plot_path == report.model_dir / PLOT_FILE
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert set(report.mean_correct_probability) == set(names)
    assert all(0.0 <= p <= 1.0 for p in report.mean_correct_probability.values())


def _box_face_azimuths(name):
    """Azimuths of the distinctive and shared side faces of a box, from its faces.yaml."""
    spec = load_object_set(builtin_object_set()).get(name)
    manifest = yaml.safe_load((spec.mesh.parent / "faces.yaml").read_text())
    distinctive, shared = [], []
    for face in manifest["faces"]:
        region = manifest["regions"][face["region"]]
        n = face["normal"]
        if n[2] != 0 or region["plain"]:
            continue  # top, bottom and plain faces are neither
        (shared if region["shared"] else distinctive).append(float(np.arctan2(n[1], n[0])))
    return distinctive, shared


def test_f_g_larger_on_distinctive_face_than_on_shared_face(trained):
    from av_drake.station.views import ViewRenderer

    report, names = trained
    model = BagOfFeatures.load(report.model_dir)
    box = names[0]
    distinctive, shared = _box_face_azimuths(box)
    assert distinctive and shared
    renderer = ViewRenderer(object_set=builtin_object_set(), object_name=box, width=160, height=120)

    def f_g(azimuths):
        return np.mean([
            model.predict(renderer.render_view(az, np.deg2rad(el), SAMPLING.radius)).f_g
            for az in azimuths for el in (10.0, 30.0)
        ])

    assert f_g(distinctive) > f_g(shared)


def _user_object_set(tmp_path):
    """A user-supplied object set: two meshes of the built-in library under new names."""
    entries = []
    for i, spec in enumerate(load_object_set(builtin_object_set()).objects[1:3]):
        folder = tmp_path / f"user_{i}"
        shutil.copytree(spec.mesh.parent, folder)
        entries.append({"name": f"thing_{i}", "mesh": f"{folder.name}/{spec.mesh.name}", "kind": spec.kind})
    path = tmp_path / "my_objects.yaml"
    path.write_text(yaml.safe_dump({"objects": entries}))
    return path


def test_cli_trains_on_a_user_object_set_and_prints_accuracy(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    object_set = _user_object_set(tmp_path)
    args = parser.parse_args([
        "--objects", str(object_set), "--out", str(tmp_path / "m"), "--n-train", "6",
        "--n-calib", "4", "--n-test", "3", "--width", "160", "--height", "120",
        "--platform-angles", "1", "--vocabulary-size", "30", "--plot-grid", "0", "0", "--no-progress",
    ])
    assert args.func is run
    assert run(args) == 0
    out = capsys.readouterr().out
    assert "held-out accuracy:" in out and "on 6 test views" in out
    model = BagOfFeatures.load(tmp_path / "m")
    assert model.class_names == ["thing_0", "thing_1"]
    assert model.metadata["object_set_sha256"] == object_set_digest(object_set)
    assert not (tmp_path / "m" / PLOT_FILE).exists()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"objects": ["no_such_object", "other"]}, "unknown object 'no_such_object'"),
        ({"objects": ["no_such_object"]}, "unknown object 'no_such_object'"),  # named before the count
        ({"objects": []}, "at least 2 objects"),
        ({"n_train": 0}, "n_train"),
        ({"plot_azimuths": -1}, "plot grid"),
    ],
)
def test_bad_arguments_raise_before_rendering(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        train_recognizer(builtin_object_set(), tmp_path, progress=False, **kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [({"width": 0}, "image size"), ({"radius": 0.0}, "radius"),
     ({"elevation_range_deg": (50.0, 10.0)}, "elevation_range_deg"), ({"n_platform_angles": 0}, "n_platform_angles")],
)
def test_bad_view_sampling_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ViewSampling(**kwargs)


def test_object_set_digest_follows_texture_changes(tmp_path):
    spec = load_object_set(builtin_object_set()).objects[0]
    folder = tmp_path / spec.mesh.parent.name
    shutil.copytree(spec.mesh.parent, folder)
    yaml_path = tmp_path / "set.yaml"
    yaml_path.write_text(yaml.safe_dump({"objects": [{"name": "thing", "mesh": f"{folder.name}/{spec.mesh.name}"}]}))
    before = object_set_digest(yaml_path)
    assert object_set_digest(yaml_path) == before
    texture = next(folder.glob("*.png"))
    texture.write_bytes(texture.read_bytes() + b"\0")
    assert object_set_digest(yaml_path) != before


def test_training_with_depth_edges_renders_the_depth_of_every_view(tmp_path):
    """Training, augmented copies, the f_g noise frames and the held-out views all describe with
    the view's depth (a describer with ``depth_edge_m`` raises without it)."""
    names = pick_objects()[1:]
    report = train_recognizer(
        builtin_object_set(), tmp_path, n_train=6, n_calib=4, n_test=4, seed=2, sampling=SAMPLING,
        params=BagOfFeaturesParams(vocabulary_size=30, depth_edge_m=0.03), objects=names, plot_azimuths=0,
        plot_elevations=0, progress=False, augment=("erase",), noise_frames=2, noise_views=1)
    model = BagOfFeatures.load(report.model_dir)
    assert model.needs_depth and model.params.depth_edge_m == 0.03
    assert report.accuracy > 0.5 and model.metadata["fg_noise"]["views"] == len(names)


def test_a_second_process_waits_for_the_training_and_takes_its_model(tmp_path, monkeypatch, capsys):
    """While another process holds the training lock, ensure_recognizer waits, then returns the
    model that process wrote, without training it again."""
    import fcntl
    import threading
    import time

    from av_drake.recognition import model_cache
    from av_drake.station.scenario import CameraParams

    monkeypatch.setenv("AV_DRAKE_CACHE", str(tmp_path / "cache"))
    object_set = builtin_object_set()
    folder = model_cache.recognizer_dir(object_set, CameraParams(), 0.35, model_cache.TrainingSize(),
                                        model_cache.TrainingOptions())
    folder.parent.mkdir(parents=True)
    monkeypatch.setattr(model_cache, "_train_into", lambda *a, **k: pytest.fail("trained a second time"))
    lock = open(folder.with_name(folder.name + ".lock"), "w")
    fcntl.flock(lock, fcntl.LOCK_EX)

    def the_other_process():
        time.sleep(0.5)
        folder.mkdir()
        (folder / "COMPLETE").write_text("held-out accuracy 1.0\n")
        lock.close()  # releases the lock

    other = threading.Thread(target=the_other_process)
    other.start()
    assert model_cache.ensure_recognizer(object_set, CameraParams(), 0.35, progress=False) == folder
    other.join()
    assert "waiting for another process training the recognizer" in capsys.readouterr().out


def test_a_set_of_one_object_is_refused_before_the_cache_is_touched(tmp_path, monkeypatch, capsys):
    from av_drake.recognition import model_cache
    from av_drake.station.scenario import CameraParams

    monkeypatch.setenv("AV_DRAKE_CACHE", str(tmp_path / "cache"))
    one = tmp_path / "one.yaml"
    mesh = (builtin_object_set().parent / "cereal_box" / "cereal_box.obj").resolve()
    one.write_text(f"objects:\n  - {{name: cereal_box, mesh: {mesh}}}\n")
    with pytest.raises(ValueError, match=r"need at least 2 objects to train a recognizer, got \['cereal_box'\]"):
        model_cache.ensure_recognizer(one, CameraParams(), 0.35, progress=False)
    assert "training" not in capsys.readouterr().out
    assert not (tmp_path / "cache").exists()


def test_train_recognizer_refuses_a_folder_of_other_files_and_warns_when_it_replaces_a_model(tmp_path, capsys,
                                                                                               monkeypatch):
    from av_drake import cli
    from av_drake.recognition import training_cli

    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text("{}")
    with pytest.raises(SystemExit):
        cli.main(["train-recognizer", "--out", str(run), "--no-progress"])
    assert "holds other files (summary.json)" in capsys.readouterr().err
    assert sorted(p.name for p in run.iterdir()) == ["summary.json"]
    model = tmp_path / "model"
    model.mkdir()
    (model / "model.json").write_text("{}")
    training_cli.check_model_out(model)
    assert f"replacing the model in {model}" in capsys.readouterr().err
    training_cli.check_model_out(tmp_path / "new")  # a new folder: nothing to say
    assert capsys.readouterr().err == ""


def test_like_runs_trains_as_the_cache_does_and_refuses_its_own_options(tmp_path, monkeypatch, capsys):
    """--like-runs: the cached recognizer's options and a UR5 run's views (so recognize --model
    warns about nothing); an option it sets itself, given too, is named."""
    from av_drake import cli
    from av_drake.recognition import training_cli
    from av_drake.recognition.gabor_training import default_sampling
    from av_drake.recognition.model_cache import TEST_LIGHTING, TrainingOptions

    with pytest.raises(SystemExit):
        cli.main(["train-recognizer", "--like-runs", "--out", str(tmp_path / "a"), "--radius", "0.3",
                  "--colour-weight", "0"])
    err = capsys.readouterr().err
    assert "--like-runs sets the training itself; drop --radius, --colour-weight" in err
    seen = {}

    def fake_train(object_set, out, **kw):
        seen.update(kw)
        raise SystemExit(0)

    monkeypatch.setattr("av_drake.recognition.training.train_recognizer", fake_train)
    with pytest.raises(SystemExit):
        cli.main(["train-recognizer", "--like-runs", "--out", str(tmp_path / "b"), "--n-train", "5"])
    options = TrainingOptions()
    assert seen["sampling"] == default_sampling() and seen["params"] == options.bof_params()
    assert seen["lighting"] == options.lighting and seen["test_lighting"] == TEST_LIGHTING
    assert seen["noise_frames"] == options.noise_frames and seen["n_train"] == 5
    assert training_cli._LIKE_RUNS_FREE  # the options it leaves alone are listed
