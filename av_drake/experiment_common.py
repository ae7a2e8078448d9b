"""What every method's run and command line share; not a method itself.

Option checks that name the bad value, the object-set option, run folders (created with a
clear error, ``summary.json``, ``trajectory.csv``, the logged trajectory), the objective
factory for :func:`av_drake.motion.esc_search.add_esc_search`, matplotlib's headless
backend, the end of a protocol batch, and one object set per run folder.
"""

import argparse
import contextlib
import csv
import dataclasses as dc
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from av_drake.control.objective import ObjectiveValue, WorkspaceBound
from av_drake._checks import is_real


def cache_dir() -> Path:
    """Where trained models are cached (``AV_DRAKE_CACHE`` or ~/.cache/av_drake)."""
    root = os.environ.get("AV_DRAKE_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "av_drake"


def add_objects_argument(parser, default_help: str) -> None:
    """The ``--objects FILE`` option (an object-set YAML; the default is the method's set)."""
    parser.add_argument("--objects", type=Path, default=None, help=f"object-set YAML (default: {default_help})")


def resolve_object_set(path, default) -> Path:
    """The object-set file a command uses (``path``, else ``default``), checked and absolute.

    Raises ValueError naming the file when it does not exist.
    """
    object_set = Path(path) if path is not None else Path(default)
    if object_set.is_dir():
        raise ValueError(f"--objects {object_set}: a folder, not an object-set file (its objects.yaml?)")
    if not object_set.is_file():
        raise ValueError(f"--objects {object_set}: no such object-set file")
    return object_set.resolve()


def check_unique(flag: str, values) -> list:
    """``values`` as a list; ValueError naming ``flag`` and the values it lists twice
    (a batch would run them once, so asking twice is a mistake worth saying)."""
    values = list(values)
    twice = sorted({str(v) for v in values if values.count(v) > 1})
    if twice:
        raise ValueError(f"{flag} lists {', '.join(twice)} more than once")
    return values


def check_turns(flag: str, angles_deg) -> list:
    """``angles_deg`` as a list; ValueError naming ``flag`` when one is not finite or two are
    the same turntable angle (60 and 420: a batch would run one condition twice, under two names)."""
    angles = list(angles_deg)
    if not all(is_real(a) and math.isfinite(a) for a in angles):
        raise ValueError(f"{flag} must be finite, got {angles!r}")
    turns = [a % 360.0 for a in angles]
    same = sorted({f"{a:g}" for a, t in zip(angles, turns) if turns.count(t) > 1})
    if same:
        raise ValueError(f"{flag} {' '.join(same)} are the same orientation on the turntable; list each once")
    return angles


def check_object_names(object_set, names) -> None:
    """Raise ValueError naming the first of ``names`` that is not in the object set, or
    one listed twice (``--only``)."""
    if names:
        check_unique("--only", names)
        from av_drake.station import load_object_set

        known = load_object_set(object_set)
        for name in names:
            known.get(name)


def check_methods(methods, known, *, aliases=None) -> list:
    """``methods`` with aliases replaced; ValueError naming the unknown ones."""
    aliases = aliases or {}
    methods = [aliases.get(m, m) for m in methods]
    bad = [m for m in methods if m not in known]
    if bad:
        raise ValueError(f"unknown method(s) {bad}; use {list(known)}")
    return check_unique("--methods", methods)


def check_positive_seconds(flag: str, value) -> float:
    """``value`` if it is a finite number > 0, else a ValueError naming ``flag``."""
    if not (is_real(value) and math.isfinite(value) and value > 0):
        raise ValueError(f"{flag} must be a positive number of seconds, got {value!r}")
    return float(value)


def non_negative_int(text) -> int:
    """argparse ``type=``: an integer >= 0."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text) -> int:
    """argparse ``type=``: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def positive_float(text) -> float:
    """argparse ``type=``: a finite number > 0."""
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def non_negative_float(text) -> float:
    """argparse ``type=``: a finite number >= 0."""
    value = float(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def folder_path(text: str) -> Path:
    """argparse ``type`` of a folder option: a Path, refusing an empty one (``Path("")`` is the
    working directory, where a run's files would land among the user's)."""
    if not str(text).strip():
        raise argparse.ArgumentTypeError("must name a folder, got ''")
    return Path(text)


#: The folders :func:`make_out_dir` created in this process, parents before children: a
#: command refused after it made its ``--out`` removes those still empty
#: (:func:`remove_empty_created_dirs`), so a bad option leaves no folder behind.
_CREATED_DIRS: list = []

#: The files :func:`start_run_folder` wrote into a fresh run folder (the diagram) whose run has
#: not finished (:func:`finish_run_folder` empties it): an interrupted or refused single run
#: removes them (:func:`remove_unfinished_run_files`), and so its folder, instead of leaving a
#: folder that looks like a run but holds only the diagram.
_UNFINISHED_FILES: list = []


def make_out_dir(path, flag: str = "--out") -> Path:
    """Create the folder ``path`` (and its parents); a ValueError naming it if that fails
    (an empty path too: the run's files would land in the working directory)."""
    if not str(path).strip():
        raise ValueError(f"{flag} must name a folder, got {str(path)!r}")
    out = Path(path)
    missing = [p for p in (out, *out.parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{flag} {out}: cannot create the folder ({e.strerror or e})") from None
    _CREATED_DIRS.extend(reversed(missing))
    return out


def remove_unfinished_run_files() -> None:
    """Remove the files of a run folder whose run did not finish (:data:`_UNFINISHED_FILES`)."""
    while _UNFINISHED_FILES:
        Path(_UNFINISHED_FILES.pop()).unlink(missing_ok=True)


def remove_empty_created_dirs() -> None:
    """Remove the folders :func:`make_out_dir` created in this process that are still empty
    (deepest first; a folder with anything in it stays). For a command refused with an error."""
    while _CREATED_DIRS:
        try:
            _CREATED_DIRS.pop().rmdir()
        except OSError:
            pass


@contextlib.contextmanager
def command_errors(parser, argv=None, prog=None):
    """How every command (``av-drake`` and the examples) ends on bad input or an interrupt:
    a ValueError is ``prog: error: ...`` with exit code 2 (and no empty ``--out`` left behind),
    an interrupted batch says what is finished and the command that resumes it (exit 130 or
    143), Ctrl-C elsewhere ``prog: interrupted`` (130); never a traceback. ``argv``: the
    command's arguments, for the resume line."""
    import shlex

    from av_drake.batch.runner import BatchInterrupted, interrupted_message

    prog = prog or parser.prog
    try:
        yield
    except ValueError as e:
        remove_unfinished_run_files()
        remove_empty_created_dirs()
        parser.exit(2, f"{prog}: error: {e}\n")
    except BatchInterrupted as e:
        # Every finished run is in the results file: say so and how to go on.
        command = shlex.join([prog, *(sys.argv[1:] if argv is None else argv)])
        parser.exit(e.exit_code, interrupted_message(e, command) + "\n")
    except KeyboardInterrupt:
        remove_unfinished_run_files()  # Ctrl-C during a single run: no folder with only its diagram
        remove_empty_created_dirs()  # e.g. Ctrl-C while a recognizer trains, before anything was written
        parser.exit(130, f"{prog}: interrupted\n")


def objective_factory(objective_params, period_sec):
    """``make_objective`` for ``add_esc_search``: an ObjectiveValue keeping each of the search's
    distances to a workspace bound (m along the sphere) above 0."""

    def make(names):
        bounds = [WorkspaceBound(0.0, "lower", name) for name in names]
        return ObjectiveValue(dc.replace(objective_params, bounds=bounds), period_sec=period_sec)

    return make


def add_trajectory_log(builder, signals, period_sec):
    """A VectorLogSink named ``trajectory_log`` on the ``signals`` system's output, every period."""
    from pydrake.systems.primitives import VectorLogSink

    log = builder.AddSystem(VectorLogSink(signals.get_output_port().size(), publish_period=period_sec))
    log.set_name("trajectory_log")
    builder.Connect(signals.get_output_port(), log.get_input_port())
    return log


def start_run_folder(out_dir, diagram, *, meshcat=None, visualizer=None, html=None):
    """Before a run: (the created folder with ``diagram.dot`` or None, a Meshcat recording or None).
    In a folder without an earlier run the diagram files count as unfinished until
    :func:`finish_run_folder`: a command interrupted or refused before then removes them."""
    from av_drake.diagram_io import MeshcatRecording, write_graphviz

    out = make_out_dir(out_dir) if out_dir is not None else None
    if out is not None:
        if (out / "summary.json").is_file():
            print(f"warning: {out} holds an earlier run (summary.json): this run replaces the files it writes, "
                  "any other file of the earlier run stays", file=sys.stderr)
        else:  # registered before they are written: Ctrl-C while `dot` renders leaves nothing either
            _UNFINISHED_FILES.extend(str(out / f"diagram.{ext}") for ext in ("dot", "svg"))
        write_graphviz(diagram, out)
    recording = MeshcatRecording(meshcat, visualizer) if (html and meshcat is not None) else None
    return out, recording


def finish_run_folder(out, write_folder, recording=None, html=None) -> None:
    """After a run: ``write_folder(out)`` and save the recording, if there is a folder.
    ``write_folder`` writes ``summary.json`` last, so a folder that has it holds a finished run
    (what :func:`start_run_folder` calls an earlier run)."""
    if out is not None:
        write_folder(out)
        _UNFINISHED_FILES.clear()
        if recording is not None:
            recording.save(html)


def timing_and_search_summary(*, sim_time, wall_time, center, radius, seed) -> dict:
    """The summary keys every ESC-search run shares: times, viewsphere, initial heading."""
    from av_drake.motion.esc_search import initial_heading

    return dict(
        sim_time=float(sim_time),
        wall_time=float(wall_time),
        real_time_factor=float(sim_time / wall_time) if wall_time > 0 and sim_time > 0 else None,
        viewsphere_center=[float(v) for v in center],
        viewsphere_radius=float(radius),
        initial_heading=initial_heading(seed),
    )


def logged_trajectory(log_sink, root_context, n_columns: int) -> np.ndarray:
    """(N, n_columns) array: sample times, then the logged vector (empty if nothing logged)."""
    log = log_sink.FindLog(root_context)
    if not log.num_samples():
        return np.zeros((0, n_columns))
    return np.column_stack([log.sample_times(), log.data().T])


def write_summary(out: Path, summary: dict) -> None:
    """``summary.json``, indented."""
    (Path(out) / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def write_trajectory_csv(out: Path, columns, trajectory, *, labels=None) -> None:
    """``trajectory.csv``: a header of ``columns``, one row per sample (6 significant digits).

    ``labels`` maps a column name to a sequence of names: that column's integer values are
    written as those names (a class, a phase).
    """
    labels = labels or {}
    index = {columns.index(name): names for name, names in labels.items()}
    with open(Path(out) / "trajectory.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in trajectory:
            writer.writerow([index[i][int(v)] if i in index else f"{v:.6g}" for i, v in enumerate(row)])


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def finish_batch(out_dir, results) -> int:
    """Print the batch's table.md and its failures; the exit code (1 if any run failed)."""
    failed = [r for r in results if r.get("error")]
    print((Path(out_dir) / "table.md").read_text())
    if failed:
        print(f"{len(failed)} runs failed; rerun the command to retry them")
    return 0 if not failed else 1


# ---------------------------------------------------------------- one object set per run folder
def _set_tail(path) -> str:
    """The object-set file and its folder's name (``grasp_objects/objects.yaml``): what a
    line made in another clone has in common with this one's path."""
    p = Path(path)
    return f"{p.parent.name}/{p.name}"


def folder_object_set(lines, out_dir):
    """The (path, SHA-256 or None) of the one object set a folder's lines were run on.

    Lines that record the set's content (``object_set_sha256``) are one set when the content
    is, wherever the file lay (a fresh clone, a copied set); lines of earlier versions have no
    content hash and are told apart by their path's last two parts (:func:`_set_tail`).
    ValueError if the lines name more than one.
    """
    digests = sorted({r["object_set_sha256"] for r in lines if r.get("object_set_sha256")})
    tails = sorted({_set_tail(r["object_set"]) for r in lines if not r.get("object_set_sha256")})
    if digests:  # a tail of the hashed lines stands for them beside the old lines'
        tails = sorted(set(tails) | {_set_tail(next(r["object_set"] for r in lines
                                                    if r.get("object_set_sha256") == digests[0]))})
    if len(tails) > 1 or len(digests) > 1:
        named = sorted({_set_tail(r["object_set"]) for r in lines})
        raise ValueError(f"--out {out_dir} holds runs of more than one object set ({', '.join(named)}; "
                         f"{len(digests)} contents): use one folder per object set")
    return lines[-1]["object_set"], (digests[0] if digests else None)


def check_folder_object_set(out_dir, object_set) -> None:
    """ValueError if ``out_dir``'s finished runs were made on another object set than
    ``object_set`` (another set, or the same file with other content: an edited mesh).

    The protocols record the set's :func:`~av_drake.station.objects.object_set_digest` in
    each line (``object_set_sha256``): the same content at another path is the same set.
    Lines of earlier versions are compared by path (:func:`_set_tail`) only.
    """
    from av_drake.batch.runner import load_results
    from av_drake.station.objects import object_set_digest

    path = Path(out_dir) / "results.jsonl"
    lines = [r for r in load_results(path) if r.get("error") is None] if path.is_file() else []
    if not lines:
        return
    theirs, digest = folder_object_set(lines, out_dir)
    same_file = _set_tail(theirs) == _set_tail(object_set)
    if digest is None:
        if not same_file:
            raise ValueError(f"--out {out_dir} holds runs of the object set {theirs}, not {object_set}: "
                             "use another --out")
        return
    mine = object_set_digest(object_set)
    if digest == mine:
        return
    if not same_file:
        raise ValueError(f"--out {out_dir} holds runs of the object set {theirs}, not {object_set}: "
                         "use another --out")
    raise ValueError(f"--out {out_dir} holds runs of {theirs} with other content (SHA-256 {digest[:12]}...; "
                     f"{object_set} now: {mine[:12]}...): the set was edited; use another --out")


def warn_about_objects(object_set_path, names, *, radius: float, fov_y_deg: float) -> None:
    """Print (to stderr) the object-set warnings about the objects ``names`` (None: all; see
    :func:`~av_drake.station.objects.object_set_warnings`: a size or an origin that would
    leave an object sunk into the turntable, cut by the image, ...) for a camera of
    ``fov_y_deg`` on a viewsphere of ``radius`` m, which ``check-objects`` and a recognizer's
    training print too: single runs and protocols show them as well."""
    from av_drake.station.objects import load_object_set, object_set_warnings

    object_set = load_object_set(object_set_path)
    prefixes = None if names is None else tuple(p for name in names for p in (f"{name} ", f"{name}:"))
    for warning in object_set_warnings(object_set, radius=radius, fov_y_deg=fov_y_deg):
        if prefixes is None or warning.startswith(prefixes):
            print(f"warning: {warning}", file=sys.stderr, flush=True)


def warn_about_object(scenario, radius: float) -> str:
    """:func:`warn_about_objects` for the run's object, its scenario's camera and the loop's
    viewsphere ``radius``. Returns the object's name (the scenario's, else the set's first, as
    the station takes it)."""
    from av_drake.station.objects import load_object_set

    name = scenario.object or load_object_set(scenario.object_set_path()).names[0]
    warn_about_objects(scenario.object_set_path(), [name], radius=radius, fov_y_deg=scenario.camera.fov_y_deg)
    return name


def check_camera_rate(scenario, loop_hz: float, what: str) -> None:
    """ValueError if the scenario's ``camera.rate_hz`` is not the loop's rate: on the UR5
    cells the loop samples the camera (every ``1 / loop_hz``; ``what`` names that parameter)
    and the rate only sets the auto exposure's period, so another value would be ignored."""
    rate = scenario.camera.rate_hz
    if not math.isclose(rate, loop_hz):
        raise ValueError(f"scenario field camera.rate_hz={rate:g}: the loop samples the camera at {what} = "
                         f"{loop_hz:g} Hz (the paper's); set camera.rate_hz to {loop_hz:g} or leave it out")


def check_depth_range(scenario, radius: float, what: str) -> None:
    """ValueError if the viewsphere's centre, ``radius`` from the camera (``what`` names that
    parameter), lies outside the scenario's ``camera.depth_range``: the depth image would hold
    no object, and beyond twice ``far`` (the colour camera's clipping range) neither would the
    colour image, with no error from the renderer."""
    near, far = scenario.camera.depth_range
    if not near < radius < far:
        raise ValueError(f"scenario field camera.depth_range={list(scenario.camera.depth_range)!r} does not hold "
                         f"the object, {radius:g} m from the camera ({what}): use near < {radius:g} < far")


def check_loop_camera(scenario, loop_hz: float, radius: float, owner: str) -> None:
    """The checks of a UR5 loop's camera (:func:`check_camera_rate`, :func:`check_depth_range`),
    against the loop's rate and viewsphere radius; ``owner`` names the parameters' class
    (``"RecognitionParams"``: its ``loop_hz`` and ``radius``)."""
    check_camera_rate(scenario, loop_hz, f"{owner}.loop_hz")
    check_depth_range(scenario, radius, f"{owner}.radius")
