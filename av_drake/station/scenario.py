"""The typed scenario that says which world to build.

A scenario is a dataclass tree loaded from YAML with Drake's ``yaml_load_typed``,
so a YAML file only needs the fields it changes::

    object: cracker_box
    platform_angle_deg: 60
    occluder: {enabled: true}
    lighting: dim
    camera: {width: 320, height: 240, rate_hz: 7.0}

``validate_scenario`` checks every field (and that the object set, the object
and its mesh exist) before anything is simulated, raising ``ValueError`` naming
the bad field.
"""

import dataclasses as dc
import math
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

from av_drake.paths import builtin_object_set
from av_drake.station.cells import PLATFORM_RISER_HEIGHT
from av_drake._checks import is_integer, is_real
from av_drake._yaml import safe_load

ROBOTS = ("ur5", "iiwa")
#: nominal, and the protocol's dim and extreme side light; low and grazing are for training
#: views under varied light; overhead is the object-learning scene's second lab light (see
#: ``lighting_parameters`` in lighting.py).
LIGHTING_PRESETS = ("nominal", "dim", "side", "low", "grazing", "overhead")
OCCLUDER_SHAPES = ("panel", "cylinder")


@dc.dataclass
class CameraParams:
    """Eye-in-hand camera intrinsics and rate."""

    width: int = 320
    height: int = 240
    fov_y_deg: float = 45.0
    rate_hz: float = 7.0
    depth_range: list[float] = dc.field(default_factory=lambda: [0.02, 3.0])
    #: Auto exposure of the colour image (:mod:`av_drake.station.exposure`: one of
    #: ``EXPOSURE_STOPS`` by centre-weighted metering). None (the default): on for the UR5's
    #: eye-in-hand camera (the recognition cell), off for the iiwa's fixed stereo pair and the
    #: grasping cell's camera, which have none (``true`` there is refused).
    auto_exposure: typing.Optional[bool] = None


@dc.dataclass
class OccluderParams:
    """An occluder standing on the table; the pose is in the world frame.

    The default stands 7 cm from the turntable's axis towards the home view (azimuth 180
    deg), on the level of the turntable's bottom (the riser's top), hiding part of the object
    from the home view. ``min_gap_m``: where the object on the turntable (a wide one, or a box
    turned so that a corner sweeps towards the occluder) would come nearer than this, the
    occluder is moved away from the turntable's axis until it is this far clear
    (:mod:`av_drake.station.occluder`; the station's ``occluder_xyz`` says where it stands);
    null: it stays at ``xyz`` and an overlap is refused.
    """

    enabled: bool = False
    shape: str = "panel"
    xyz: list[float] = dc.field(default_factory=lambda: [-0.07, 0.05, PLATFORM_RISER_HEIGHT])
    yaw_deg: float = 90.0
    min_gap_m: typing.Optional[float] = 0.01


@dc.dataclass
class HeldGraspParams:
    """How the iiwa holds its object: a grasp pose drawn with ``Scenario.seed``.

    The object's bounding-box centre sits at the hand's ``object_mount`` frame, moved by a
    uniform offset of at most ``max_offset_m`` per axis and turned by at most
    ``max_yaw_deg`` about the approach axis and ``max_tilt_deg`` about the other two.
    """

    max_offset_m: float = 0.01
    max_yaw_deg: float = 20.0
    max_tilt_deg: float = 5.0


@dc.dataclass
class Scenario:
    """Everything that defines one simulated world.

    ``object_set`` is a path to an object-set YAML (empty = the built-in set);
    ``object`` a name in it (empty = its first object).  ``initial_q`` is the
    arm's starting configuration (empty = the robot's home posture).
    """

    robot: str = "ur5"
    object_set: str = ""
    object: str = ""
    platform_angle_deg: float = 0.0
    occluder: OccluderParams = dc.field(default_factory=OccluderParams)
    lighting: str = "nominal"
    camera: CameraParams = dc.field(default_factory=CameraParams)
    initial_q: list[float] = dc.field(default_factory=list)
    time_step: float = 0.01
    seed: int = 0
    held_grasp: HeldGraspParams = dc.field(default_factory=HeldGraspParams)
    stereo_baseline_m: float = 0.07  # iiwa: right camera of the fixed stereo pair along +x_C
    backdrop: bool = False  # iiwa: a textured lab wall behind the workspace (models/scene/backdrop)

    def object_set_path(self) -> Path:
        """The object-set YAML this scenario uses."""
        return Path(self.object_set) if self.object_set else builtin_object_set()


def scenario_differences(value, default) -> dict:
    """The nested fields of dataclass ``value`` that differ from ``default``'s, as plain data."""
    out = {}
    for field in dc.fields(value):
        a, b = getattr(value, field.name), getattr(default, field.name)
        if dc.is_dataclass(a):
            sub = scenario_differences(a, b)
            if sub:
                out[field.name] = sub
        elif a != b:
            out[field.name] = list(a) if isinstance(a, (list, tuple)) else a
    return out


def load_scenario(filename=None, *, data=None, child_name=None, defaults: Scenario | None = None) -> Scenario:
    """Load and validate a Scenario from a YAML file or a YAML string.

    Parameters
    ----------
    filename : path of a YAML file (mutually exclusive with ``data``).
    data : YAML text.
    child_name : optional top-level key to read (e.g. a named scenario in a
        ``*.scenarios.yaml`` file).
    defaults : the values of the fields the file leaves out (default ``Scenario()``; the
        grasping commands': the household grasp set as the object set).
    """
    defaults = Scenario() if defaults is None else defaults
    if (filename is None) == (data is None):
        raise ValueError("load_scenario needs exactly one of filename= or data=")
    where = f"scenario file {filename}" if filename is not None else "scenario text"
    if filename is not None:
        if not Path(filename).is_file():
            raise ValueError(f"scenario file {filename} does not exist")
        data = Path(filename).read_text()
    try:
        raw = safe_load(data)
    except yaml.YAMLError as e:
        raise ValueError(f"malformed {where}: {e}") from None
    if child_name is not None:
        if not isinstance(raw, dict) or child_name not in raw:
            raise ValueError(f"{where} has no scenario named {child_name!r}")
        raw = raw[child_name]
    _check_structure(raw if raw is not None else {}, Scenario, "", where)
    try:
        # An empty file (or only comments) gives no field: the default scene, as a file that
        # changes nothing should (Drake's reader wants a mapping at the root).
        scenario = dc.replace(defaults) if raw is None else yaml_load_typed(schema=Scenario, data=data,
                                                                            defaults=defaults, child_name=child_name)
    except (RuntimeError, TypeError, AssertionError, KeyError) as e:
        # The structure is checked above; what is left are value types, which
        # Drake's reader names in its message.
        raise ValueError(f"malformed {where}: {e}") from None
    if (filename is not None and isinstance(raw, dict) and raw.get("object_set")
            and not Path(scenario.object_set).is_absolute()):  # the file's own path, not a default's
        scenario.object_set = str((Path(filename).parent / scenario.object_set).resolve())
    try:
        validate_scenario(scenario)
    except ValueError as e:  # a bad value: say which file holds it
        raise ValueError(f"{where}: {e}") from None
    return scenario


def _check_structure(raw, schema, prefix, where):
    """Reject unknown keys and non-mappings where a dataclass is expected, naming the field."""
    label = prefix.rstrip(".") or "top level"
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: {label} must be a mapping of fields, got {raw!r}")
    fields = {f.name: f for f in dc.fields(schema)}
    for key, value in raw.items():
        if key not in fields:
            raise ValueError(f"{where}: unknown scenario field {prefix}{key!r} "
                             f"(known: {', '.join(fields)})")
        sub = fields[key].type
        if dc.is_dataclass(sub):
            _check_structure(value, sub, f"{prefix}{key}.", where)
        elif sub in (float, int) or sub == list[float]:
            _check_numbers(value, sub, f"{prefix}{key}", where)
        elif sub == typing.Optional[float] and value is not None:
            _check_numbers(value, float, f"{prefix}{key}", where)


def _check_numbers(value, kind, name, where):
    """A number field (or a list of numbers) given as text or another non-number: a ValueError
    naming the field, before Drake's reader says only which string it could not convert."""
    if kind == list[float]:
        if not isinstance(value, list):
            return  # not a list at all: Drake's reader names the field
        items, what = value, "a list of numbers"
    else:
        items, what = [value], ("an int" if kind is int else "a number")
    if any(not is_real(v) for v in items):
        raise ValueError(f"{where}: scenario field {name} must be {what}, got {value!r}")


def _finite(name, value, *, positive=False):
    if not is_real(value) or not math.isfinite(value):
        raise ValueError(f"scenario field {name} must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise ValueError(f"scenario field {name} must be positive, got {value!r}")


def validate_scenario(scenario: Scenario) -> None:
    """Raise ValueError naming the first bad field of ``scenario``.

    Also loads the object set, so an unknown object name or a missing mesh
    is reported here, before any simulation.
    """
    from av_drake.station.objects import load_object_set

    if scenario.robot not in ROBOTS:
        raise ValueError(f"scenario field robot={scenario.robot!r} is not one of {ROBOTS}")
    if scenario.lighting not in LIGHTING_PRESETS:
        raise ValueError(
            f"scenario field lighting={scenario.lighting!r} is not one of {LIGHTING_PRESETS}"
        )
    _finite("platform_angle_deg", scenario.platform_angle_deg)
    if not is_integer(scenario.seed) or scenario.seed < 0:
        raise ValueError(f"scenario field seed must be a non-negative int (--seed), got {scenario.seed!r}")
    _finite("time_step", scenario.time_step, positive=True)
    cam = scenario.camera
    for name in ("width", "height"):
        value = getattr(cam, name)
        if not is_integer(value) or not 16 <= value <= 4096:
            raise ValueError(f"scenario field camera.{name} must be an int in [16, 4096], got {value!r}")
    _finite("camera.fov_y_deg", cam.fov_y_deg, positive=True)
    if not cam.fov_y_deg < 170:
        raise ValueError(f"scenario field camera.fov_y_deg must be < 170, got {cam.fov_y_deg!r}")
    _finite("camera.rate_hz", cam.rate_hz, positive=True)
    if len(cam.depth_range) != 2 or not 0 < cam.depth_range[0] < cam.depth_range[1]:
        raise ValueError(
            f"scenario field camera.depth_range must be [near, far] with 0 < near < far, "
            f"got {cam.depth_range!r}"
        )
    if not (cam.auto_exposure is None or isinstance(cam.auto_exposure, bool)):
        raise ValueError(f"scenario field camera.auto_exposure must be true, false or null, got {cam.auto_exposure!r}")
    occ = scenario.occluder
    if occ.shape not in OCCLUDER_SHAPES:
        raise ValueError(f"scenario field occluder.shape={occ.shape!r} is not one of {OCCLUDER_SHAPES}")
    if len(occ.xyz) != 3:
        raise ValueError(f"scenario field occluder.xyz must have 3 numbers, got {occ.xyz!r}")
    for i, v in enumerate(occ.xyz):
        _finite(f"occluder.xyz[{i}]", v)
    _finite("occluder.yaw_deg", occ.yaw_deg)
    if occ.min_gap_m is not None:
        _finite("occluder.min_gap_m", occ.min_gap_m)
        if occ.min_gap_m < 0:
            raise ValueError(f"scenario field occluder.min_gap_m must be >= 0 or null, got {occ.min_gap_m!r}")
    grasp = scenario.held_grasp
    for name in ("max_offset_m", "max_yaw_deg", "max_tilt_deg"):
        _finite(f"held_grasp.{name}", getattr(grasp, name))
        if getattr(grasp, name) < 0:
            raise ValueError(f"scenario field held_grasp.{name} must be >= 0, got {getattr(grasp, name)!r}")
    _finite("stereo_baseline_m", scenario.stereo_baseline_m, positive=True)
    if not isinstance(scenario.backdrop, bool):
        raise ValueError(f"scenario field backdrop must be true or false, got {scenario.backdrop!r}")
    for i, v in enumerate(scenario.initial_q):
        _finite(f"initial_q[{i}]", v)
    object_set = load_object_set(scenario.object_set_path())
    if scenario.object:
        object_set.get(scenario.object)
