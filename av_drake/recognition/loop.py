"""Active object recognition: the closed loop (Table I of Calli et al. 2018).

All Drake systems, wired in one DiagramBuilder::

    station.camera.color_image -> Recognizer -> f_g, probabilities, best_class
        (or, with the Gabor-jet recognizer, also camera.depth_image, camera pose
         -> DepthObjectRegion -> object_mask -> GaborJetRecognizer: the same outputs)
    ObjectiveValue(f_g, workspace = viewsphere coordinates) -> objective      (eqs. 14-16)
    optimizer(objective, restart) -> velocity         (NN-ESC, eqs. 1-13, or a baseline)
    MatrixGain R(theta) (seeded random initial direction) [-> StallEscape, nn_esc_stall_sec > 0]
    -> ViewsphereIntegrator
    -> X_WC_desired -> CameraDiffIK(<robot>.position) -> <robot>.velocity_command

The search chain (objective to diff IK) is :func:`av_drake.motion.esc_search.add_esc_search`.
A ``RecognitionSupervisor`` (:mod:`av_drake.recognition.supervisor`; experiment logic, not part
of the optimizer) restarts the optimizer and the time barrier when the most probable class
changes, keeps the highest probability seen per class (the guess of a run that runs out of
time), and flags the stop when the object's own class (``stop_on="true_class"``, the default)
or the most probable one (``"best_class"``) reaches ``stop_probability`` (95%); the run ends
there or after ``duration_sec`` (30 s).
"""

import dataclasses as dc
import math
import sys

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Gain

from av_drake.control.baselines import Passive, RandomWalk, ViewpointSweep, sweep_viewpoints
from av_drake.control.escape import EscapeParams, StallEscape
from av_drake.control.nn_esc import NnEsc, NnEscParams
from av_drake.control.objective import (
    ObjectiveParams, barrier_for_nn_esc, fg_filter_gain, filtered_noise_ratio, time_barrier_for_arc)
from av_drake.control.perturbation_esc import PerturbationEsc, PerturbationEscParams
from av_drake.experiment_common import add_trajectory_log, check_loop_camera, objective_factory
from av_drake.motion.esc_search import add_esc_search, initial_heading
from av_drake.recognition.fg_terms import EvidenceTerm, TopScore  # noqa: F401 (re-exported)
from av_drake.recognition.fg_noise import FG_SCALES, NOISE_MULTIPLE, fg_scale, model_noise_std, resolve_fg_scale
from av_drake.perception.recognizer import check_class_margin, check_occlusion_edge_m
from av_drake.recognition.recognizers import add_recognizer, check_recognizer, recognizer_kind
from av_drake.recognition.supervisor import (  # noqa: F401 (re-exported)
    STOP_RULES, RecognitionSupervisor, check_stop_rule, restart_signal, stop_class_index, supervisor_initial_state,
    supervisor_update)
from av_drake.station import MakeStation, Scenario
from av_drake._checks import is_real, plain_numbers

#: Whose hyperplane distance the NN-ESC's f_g is (``RecognitionParams.nn_esc_fg_class``): the default first.
FG_CLASSES = ("best", "max")

#: The optimizers of a run, the main method first; ``passive`` is the initial view only.
OPTIMIZERS = ("nn_esc", "passive", "random_walk", "viewpoint_sweep", "perturbation_esc")
#: The escape leg's default duration (s; ``RecognitionParams.nn_esc_leg_sec``): 39 deg of arc at 0.02 m/s,
#: r 0.35 m (8 s, 26 deg, until 2026-12-25; 12 s measured on all six protocol sets before it became the default).
LEG_SEC = 12.0
#: The stall before an escape leg (s; ``RecognitionParams.nn_esc_stall_sec``): both chosen before
#: any run and not varied since; the recognition default since 2026-12-25.
STALL_SEC = 5.0
#: The recognition loop's NN-ESC: the paper's parameters; a class restart keeps the direction.
RECOGNITION_NN_ESC = NnEscParams(restart_mode="keep")


@dc.dataclass
class RecognitionParams:
    """Parameters of one active-recognition run (the scenario says which world).

    Angles in degrees.  ``radius`` is the viewsphere radius (m) around the object
    centre; the camera starts at (``initial_azimuth_deg``, ``initial_elevation_deg``).
    The workspace barrier keeps the elevation inside ``elevation_limits_deg`` and the
    azimuth within ``azimuth_half_range_deg`` of the start: the patch of the viewsphere
    the ceiling-mounted UR5 reaches from its home branch (``results/reach/README.md``:
    elevation 0-80 deg at every azimuth; the lower bound keeps 5 deg off the table-level
    row, the half range 170 deg keeps the pan joint within one turn of home).  The barrier is
    ``objective.barrier``, or when that is None derived from ``nn_esc``, ``speed`` and
    ``loop_hz`` (:func:`~av_drake.control.objective.barrier_for_nn_esc`; every optimizer sees
    the same objective); the viewsphere integrator clamps one motion step inside the bounds.
    ``recognizer`` names the recognizer kind (:mod:`av_drake.recognition.recognizers`):
    ``bof`` (bag of features, the default) or ``gabor`` (Gabor-jet SVM); the model given
    to :func:`build_recognition_loop` must be of that kind.
    ``fg_scale``: ``"noise"`` multiplies the recognizer's f_g by
    :func:`~av_drake.recognition.fg_noise.fg_scale` of the model's own f_g noise estimate
    (delta_1 = 3 noise standard deviations, issue #13 part 3; the model must carry one:
    ``train-recognizer --noise-frames N``); ``"margin"`` passes f_g in SVM margin units as it
    is (eq. 14 literally); ``"auto"`` (the default) is ``"noise"`` for the NN-ESC when the model
    carries an estimate (the cached bag-of-features recognizers do) and ``"margin"`` otherwise
    (baselines, whose parameters are in margin units; Gabor-jet classifiers, which have no
    estimate): :func:`loop_fg_kind`. The logged ``f_g`` column is the scaled value;
    :func:`loop_fg_scale` the factor.
    ``nn_esc_time_arc_deg`` (NN-ESC only; 0, the default: off): eq. 16 as the paper words it
    (:func:`loop_objective_params`): the maximum of f_g and tau_p belong to the NN-ESC's
    current cycle, a new maximum must beat the old by three noise standard deviations, and
    the horizon tau_o is the time to travel this arc of the viewsphere at ``speed``.
    ``nn_esc_class_restart`` (NN-ESC only; True, the default, the paper's restart): the
    supervisor's restart on a best-class change reaches the NN-ESC and its objective; False:
    it does not (the time barrier's tau_p then runs across class changes).
    ``class_margin``: hysteresis of the recognizer's most probable class (probability units;
    0, the default: the arg-max; :func:`~av_drake.perception.recognizer.most_probable_class`).
    ``nn_esc_evidence`` (NN-ESC only; 0, the default: off, eq. 14): K > 0 adds
    K * delta_1 * log2(n) to the f_g the objective sees, n the image's local features
    (:class:`EvidenceTerm`): a doubling of the evidence counts as K hysteresis widths.
    ``occlusion_edge_m`` (the bag-of-features recognizer's; 0: off): drop the SIFT keypoints on
    a depth edge between two surfaces of the viewsphere's object region, e.g. an occluder's rim
    (``RecognizerParams.occlusion_edge_m``; every optimizer's recognizer alike).
    ``nn_esc_noise_multiple`` (NN-ESC only; ``NOISE_MULTIPLE`` = 3, the default): with the noise
    scale, delta_1 sits this many noise standard deviations wide.
    ``nn_esc_fg_class`` (NN-ESC only; ``"best"``, the default, eq. 14): whose hyperplane distance
    is f_g: ``"best"`` the most probable class's (the paper's); ``"max"`` the largest over the
    classes in the current image (:class:`TopScore`), whichever class it belongs to. The noise
    scale is still the model's estimate for the best class's distance; the largest of K noisy
    distances has a somewhat different (upward-biased) noise.
    ``nn_esc_stall_sec`` (NN-ESC only; ``STALL_SEC`` = 5, the default; 0: off, the paper's
    NN-ESC): a coverage escape leg (:class:`~av_drake.control.escape.StallEscape`, not in the
    paper): after this long without the objective rising by delta_1, ``nn_esc_leg_sec``
    straight towards the least visited part of the workspace, at the NN-ESC's speed
    (docs/recognition_studies.md, "The escape leg becomes the default").
    ``nn_esc``: the paper's recognition parameters with ``restart_mode="keep"``
    (:data:`RECOGNITION_NN_ESC`): a best-class restart restarts the reference and keeps the
    search direction (docs/recognition_studies.md, "The class restart keeps the direction").
    ``stop_on`` (:data:`~av_drake.recognition.supervisor.STOP_RULES`): ``"true_class"`` (the
    default, the paper's experiment) ends the run when the object's own class reaches
    ``stop_probability``; ``"best_class"`` when the most probable class does, whichever it is
    (what a system that does not know the object can do).
    """

    optimizer: str = "nn_esc"
    recognizer: str = "bof"
    duration_sec: float = 30.0
    stop_probability: float = 0.95
    loop_hz: float = 7.0
    motion_hz: float = 20.0
    radius: float = 0.35
    initial_azimuth_deg: float = 180.0
    initial_elevation_deg: float = 45.0
    elevation_limits_deg: tuple = (5.0, 80.0)
    azimuth_half_range_deg: float = 170.0
    speed: float = 0.02  # the NN-ESC's U; baselines move at the same speed
    filter_time_constant: float = 0.5
    nn_esc: NnEscParams = dc.field(default_factory=lambda: RECOGNITION_NN_ESC)
    objective: ObjectiveParams = dc.field(default_factory=ObjectiveParams)
    fg_scale: str = "auto"
    nn_esc_fg_filter_sec: float = 0.0
    nn_esc_time_arc_deg: float = 0.0
    nn_esc_class_restart: bool = True
    class_margin: float = 0.0
    nn_esc_evidence: float = 0.0
    occlusion_edge_m: float = 0.0
    nn_esc_noise_multiple: float = NOISE_MULTIPLE
    nn_esc_fg_class: str = "best"
    nn_esc_stall_sec: float = STALL_SEC
    nn_esc_leg_sec: float = LEG_SEC
    stop_on: str = "true_class"

    def __post_init__(self):
        plain_numbers(self)
        check_class_margin(self.class_margin, "RecognitionParams.class_margin")
        check_stop_rule(self.stop_on, "RecognitionParams.stop_on")
        k = self.nn_esc_noise_multiple
        if not (is_real(k) and math.isfinite(k) and k > 0):
            raise ValueError(f"RecognitionParams.nn_esc_noise_multiple must be finite and > 0, got {k!r}")
        edge_m = check_occlusion_edge_m(self.occlusion_edge_m, "RecognitionParams.occlusion_edge_m")
        if edge_m > 0 and self.recognizer != "bof":
            raise ValueError(f"RecognitionParams.occlusion_edge_m applies to the bof recognizer only, got "
                             f"recognizer {self.recognizer!r}")
        k = self.nn_esc_evidence
        if not (is_real(k) and math.isfinite(k) and k >= 0):
            raise ValueError(f"RecognitionParams.nn_esc_evidence must be finite and >= 0, got {k!r}")
        if not isinstance(self.nn_esc_class_restart, bool):
            raise ValueError(f"RecognitionParams.nn_esc_class_restart must be a bool, got {self.nn_esc_class_restart!r}")
        if self.nn_esc_fg_class not in FG_CLASSES:
            raise ValueError(f"RecognitionParams.nn_esc_fg_class must be one of {FG_CLASSES}, "
                             f"got {self.nn_esc_fg_class!r}")
        if self.fg_scale not in FG_SCALES:
            raise ValueError(f"RecognitionParams.fg_scale must be one of {FG_SCALES}, got {self.fg_scale!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r}; use one of {OPTIMIZERS}")
        check_recognizer(self.recognizer)
        s, leg = self.nn_esc_stall_sec, self.nn_esc_leg_sec
        if not (is_real(s) and math.isfinite(s) and s >= 0):
            raise ValueError(f"RecognitionParams.nn_esc_stall_sec must be finite and >= 0, got {s!r}")
        if not (is_real(leg) and math.isfinite(leg) and leg > 0):
            raise ValueError(f"RecognitionParams.nn_esc_leg_sec must be finite and > 0, got {leg!r}")
        if self.nn_esc_stall_sec == 0 and self.nn_esc_leg_sec != LEG_SEC:
            raise ValueError(f"RecognitionParams.nn_esc_leg_sec={self.nn_esc_leg_sec!r} needs RecognitionParams.nn_esc_stall_sec > 0 "
                             "(the escape leg is off)")
        t = self.nn_esc_fg_filter_sec
        if not (is_real(t) and math.isfinite(t) and t >= 0):
            raise ValueError(f"RecognitionParams.nn_esc_fg_filter_sec must be finite and >= 0, got {t!r}")
        a = self.nn_esc_time_arc_deg
        if not (is_real(a) and math.isfinite(a) and 0 <= a < 360):
            raise ValueError(f"RecognitionParams.nn_esc_time_arc_deg must be in [0, 360), got {a!r}")
        for name in ("duration_sec", "loop_hz", "motion_hz", "radius", "speed"):
            v = getattr(self, name)
            if not (is_real(v) and math.isfinite(v) and v > 0):
                raise ValueError(f"RecognitionParams.{name} must be positive, got {v!r}")
        if not 0 < self.stop_probability <= 1:
            raise ValueError(f"stop_probability must be in (0, 1], got {self.stop_probability!r}")
        lo, hi = self.elevation_limits_deg
        if not -89 < lo < self.initial_elevation_deg < hi < 89:
            raise ValueError(
                "need -89 < elevation_limits_deg[0] < initial_elevation_deg < elevation_limits_deg[1] < 89, "
                f"got {self.elevation_limits_deg!r} and {self.initial_elevation_deg!r}")
        if self.nn_esc.U != self.speed:
            self.nn_esc = dc.replace(self.nn_esc, U=self.speed)


class RunSignals(LeafSystem):
    """Concatenates what a run logs into one vector (see ``TRAJECTORY_COLUMNS``).

    .. pydrake_system::

        name: RunSignals
        input_ports:
        - X_WC
        - objective
        - f_g
        - velocity
        - probabilities
        - best_class
        output_ports:
        - signals
    """

    def __init__(self, *, num_classes, true_class):
        super().__init__()
        self._k = int(num_classes)
        self._true = int(true_class)
        self._X = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._f = self.DeclareVectorInputPort("objective", 1)
        self._fg = self.DeclareVectorInputPort("f_g", 1)
        self._u = self.DeclareVectorInputPort("velocity", 2)
        self._p = self.DeclareVectorInputPort("probabilities", self._k)
        self._best = self.DeclareVectorInputPort("best_class", 1)
        self.DeclareVectorOutputPort("signals", len(TRAJECTORY_COLUMNS) - 1, self._calc)

    def _calc(self, context, output):
        X = self._X.Eval(context)
        q = X.rotation().ToQuaternion()
        p = self._p.Eval(context)
        best = int(self._best.Eval(context)[0])
        output.SetFromVector(np.concatenate([
            X.translation(), [q.w(), q.x(), q.y(), q.z()],
            self._f.Eval(context), self._fg.Eval(context), self._u.Eval(context),
            [best, p[best], p[self._true] if self._true >= 0 else np.nan]]))


TRAJECTORY_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz", "f", "f_g", "u_x", "u_y",
                      "best_class", "p_best", "p_true")


@dc.dataclass
class RecognitionLoop:
    """A built recognition diagram and the handles a run needs."""

    diagram: object
    station: object
    recognizer: object
    supervisor: object
    viewsphere: object
    log: object
    q0: np.ndarray
    true_class: int
    class_names: list
    center: np.ndarray


def build_recognition_loop(scenario: Scenario, params: RecognitionParams, model, *, meshcat=None) -> RecognitionLoop:
    """Wire station, recognizer, supervisor and the ESC search (objective to diff IK).

    ``model``: a BagOfFeatures (``params.recognizer == "bof"``) or a GaborJetClassifier
    (``"gabor"``); see :func:`~av_drake.recognition.recognizers.add_recognizer`.  If the
    model's classes do not include the scene's object, ``true_class`` is -1 (no p_true).
    """
    kind = recognizer_kind(model)
    if kind != params.recognizer:
        raise ValueError(f"RecognitionParams.recognizer is {params.recognizer!r} but the model is a "
                         f"{type(model).__name__} (recognizer {kind!r})")
    names = list(model.class_names)
    check_loop_camera(scenario, params.loop_hz, params.radius, "RecognitionParams")
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario, meshcat=meshcat))
    if station.occluder_clearance is not None and station.occluder_clearance > params.radius:
        print(f"warning: the occluder stands {station.occluder_clearance:.2f} m from the object, farther than the "
              f"camera ({params.radius:g} m): it hides nothing of it (scenario field occluder.xyz)", file=sys.stderr)
    robot = station.robot
    true_class = names.index(station.object_spec.name) if station.object_spec.name in names else -1
    period = 1.0 / params.loop_hz

    recognizer = add_recognizer(builder, station, model, period_sec=period,
                                time_constant=params.filter_time_constant, radius=params.radius,
                                class_margin=params.class_margin, occlusion_edge_m=params.occlusion_edge_m)

    supervisor = builder.AddSystem(RecognitionSupervisor(
        num_classes=len(names), period_sec=period, stop_probability=params.stop_probability,
        stop_class=stop_class_index(params.stop_on, true_class)))
    supervisor.set_name("supervisor")
    builder.Connect(recognizer.GetOutputPort("probabilities"), supervisor.GetInputPort("probabilities"))
    builder.Connect(recognizer.GetOutputPort("best_class"), supervisor.GetInputPort("best_class"))

    az0 = np.deg2rad(params.initial_azimuth_deg)
    el0 = np.deg2rad(params.initial_elevation_deg)
    el_limits = tuple(np.deg2rad(params.elevation_limits_deg))
    az_half = np.deg2rad(params.azimuth_half_range_deg)
    optimizer = make_optimizer(params, period, scenario.seed, az0, el0, el_limits, az_half)
    search = add_esc_search(
        builder, optimizer, plant=station.control_plant, camera_frame=station.control_camera_frame,
        robot_position=station.GetOutputPort(f"{robot}.position"),
        joint_velocity_command=station.GetInputPort(f"{robot}.velocity_command"),
        center=station.object_center, radius=params.radius, initial_azimuth=az0, initial_elevation=el0,
        elevation_limits=el_limits, azimuth_half_range=az_half,
        make_objective=objective_factory(loop_objective_params(params, model), period),
        # The optimizers' first direction is fixed (-U, 0): rotate it by a seeded angle.
        # The sweep heads for its viewpoints itself.
        heading=None if params.optimizer == "viewpoint_sweep" else initial_heading(scenario.seed),
        period_sec=1.0 / params.motion_hz, q_guess=station.home_q,
        # The clamp (last line of defence) one motion step inside the bounds: the arm's lag.
        clamp_inset=params.speed / params.motion_hz,
        velocity_stage=escape_stage(params, period, az0, el_limits, az_half))
    objective = search.objective
    f_g = recognizer.GetOutputPort("f_g")
    if params.optimizer == "nn_esc" and params.nn_esc_fg_class == "max":
        top = builder.AddNamedSystem("top_score", TopScore(len(names)))
        builder.Connect(recognizer.GetOutputPort("scores"), top.get_input_port())
        f_g = top.get_output_port()
    if loop_fg_kind(params, model) != "margin":
        scale = builder.AddNamedSystem("f_g_scale", Gain(loop_fg_scale(params, model), 1))
        builder.Connect(f_g, scale.get_input_port())
        f_g = scale.get_output_port()
    if params.optimizer == "nn_esc" and params.nn_esc_evidence > 0:
        evidence = builder.AddNamedSystem("evidence", EvidenceTerm(params.nn_esc_evidence * params.nn_esc.delta1))
        builder.Connect(f_g, evidence.GetInputPort("f_g"))
        builder.Connect(recognizer.GetOutputPort("num_features"), evidence.GetInputPort("num_features"))
        builder.Connect(evidence.GetOutputPort("f"), objective.GetInputPort("f_g"))
    else:
        builder.Connect(f_g, objective.GetInputPort("f_g"))
    if params.optimizer != "nn_esc" or params.nn_esc_class_restart:
        builder.Connect(supervisor.GetOutputPort("restart"), objective.GetInputPort("restart"))
        builder.Connect(supervisor.GetOutputPort("restart"), optimizer.GetInputPort("restart"))
    if objective.HasInputPort("cycles"):  # eq. 16 per cycle (nn_esc_time_arc_deg)
        builder.Connect(optimizer.GetOutputPort("cycles"), objective.GetInputPort("cycles"))

    signals = builder.AddSystem(RunSignals(num_classes=len(names), true_class=true_class))
    signals.set_name("run_signals")
    builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), signals.GetInputPort("X_WC"))
    builder.Connect(objective.GetOutputPort("objective"), signals.GetInputPort("objective"))
    builder.Connect(f_g, signals.GetInputPort("f_g"))
    builder.Connect(search.velocity, signals.GetInputPort("velocity"))
    builder.Connect(recognizer.GetOutputPort("probabilities"), signals.GetInputPort("probabilities"))
    builder.Connect(recognizer.GetOutputPort("best_class"), signals.GetInputPort("best_class"))
    log = add_trajectory_log(builder, signals, period)

    diagram = builder.Build()
    diagram.set_name("active_recognition")
    return RecognitionLoop(diagram=diagram, station=station, recognizer=recognizer, supervisor=supervisor,
                           viewsphere=search.viewsphere, log=log, q0=search.q0, true_class=true_class,
                           class_names=names, center=np.asarray(station.object_center))


def loop_fg_kind(params: RecognitionParams, model) -> str:
    """``"noise"`` or ``"margin"``: ``params.fg_scale`` for this run. ``"auto"`` is ``"noise"``
    for the NN-ESC with a model that carries an f_g noise estimate (the noise scale sets the
    NN-ESC's hysteresis widths against the noise) and ``"margin"`` otherwise: a baseline keeps
    f_g in the units its own parameters were set in (perturbation ESC's gain multiplies f)."""
    if params.fg_scale == "auto" and params.optimizer != "nn_esc":
        return "margin"
    return resolve_fg_scale(params.fg_scale, model)


def loop_fg_scale(params: RecognitionParams, model) -> float:
    """The factor on f_g (``params.fg_scale``). With ``"noise"`` it puts delta_1 at three (the
    NN-ESC: ``nn_esc_noise_multiple``) noise standard deviations of the f_g the optimizer sees:
    with the NN-ESC's f_g filter that is the filtered noise, the model's estimate times :func:`~av_drake.control.objective.filtered_noise_ratio`
    (white noise through the filter), so the factor is divided by that ratio."""
    kind = loop_fg_kind(params, model)
    multiple = params.nn_esc_noise_multiple if params.optimizer == "nn_esc" else NOISE_MULTIPLE
    scale = fg_scale(model, kind, params.nn_esc.delta1, multiple)
    nn_filter = params.optimizer == "nn_esc" and params.nn_esc_fg_filter_sec > 0
    tau = params.nn_esc_fg_filter_sec if nn_filter else params.objective.fg_time_constant
    if kind == "noise" and tau > 0:
        scale /= filtered_noise_ratio(fg_filter_gain(tau, 1.0 / params.loop_hz))
    return scale


def loop_objective_params(params: RecognitionParams, model=None) -> ObjectiveParams:
    """``params.objective`` with its workspace barrier derived from the run's NN-ESC, speed and
    camera rate when not given (the same barrier for every optimizer: one objective).

    NN-ESC only: ``nn_esc_fg_filter_sec`` sets the f_g filter; ``nn_esc_time_arc_deg`` > 0 sets
    eq. 16 as the paper words it ("the maximum value of f_g ... in the current state of the
    optimizer"): the best f_g is forgotten at every new W-switch cycle of the NN-ESC
    (``reset_on_cycle``) as at a restart; a new maximum must exceed the best by
    ``NOISE_MULTIPLE`` standard deviations of the f_g noise the objective sees (the model's
    own estimate, times the f_g scale and the filter's noise ratio; needs ``model``); and
    (tau_o, mu_o) = :func:`~av_drake.control.objective.time_barrier_for_arc` of that arc on the
    viewsphere at the run's speed, f_o falling by about the NN-ESC's Delta one sample before tau_o
    (exactly with ``time_barrier_rate`` inf; the relaxed default continues the log linearly from its knee).
    """
    objective = params.objective
    nn = params.optimizer == "nn_esc"
    period = 1.0 / params.loop_hz
    if nn and params.nn_esc_fg_filter_sec > 0:
        objective = dc.replace(objective, fg_time_constant=params.nn_esc_fg_filter_sec)
    if nn and params.nn_esc_time_arc_deg > 0:
        if model is None:
            raise ValueError("nn_esc_time_arc_deg needs the model (its f_g noise estimate)")
        # The noise of f_g in eq. 14: the model's estimate, scaled, through the filter.
        sigma = model_noise_std(model) * loop_fg_scale(params, model)
        if objective.fg_time_constant > 0:
            sigma *= filtered_noise_ratio(fg_filter_gain(objective.fg_time_constant, period))
        arc = params.radius * math.radians(params.nn_esc_time_arc_deg)
        tau_o, mu_o = time_barrier_for_arc(arc, params.speed, period, params.nn_esc.Delta)
        objective = dc.replace(objective, improvement_threshold=NOISE_MULTIPLE * sigma, reset_on_cycle=True,
                               tau_o=tau_o, mu_o=mu_o)
    return dc.replace(objective, barrier=loop_barrier(params))


def loop_barrier(params: RecognitionParams):
    """The run's workspace barrier: ``params.objective.barrier``, or when that is None the one
    derived from the NN-ESC, speed and camera rate (:func:`~av_drake.control.objective.barrier_for_nn_esc`).
    The objective and the escape leg (which ends clear of its onset) both take it from here."""
    if params.objective.barrier is not None:
        return params.objective.barrier
    return barrier_for_nn_esc(params.nn_esc, 1.0 / params.loop_hz, params.speed)


def escape_stage(params: RecognitionParams, period, az0, el_limits, az_half):
    """The ``velocity_stage`` of the NN-ESC's escape leg (``nn_esc_stall_sec`` > 0), else None."""
    if params.optimizer != "nn_esc" or params.nn_esc_stall_sec <= 0:
        return None
    escape_params = EscapeParams(stall_sec=params.nn_esc_stall_sec, leg_sec=params.nn_esc_leg_sec,
                                 threshold=params.nn_esc.delta1, speed=params.speed, radius=params.radius,
                                 elevation_limits=el_limits, azimuth_limits=(az0 - az_half, az0 + az_half),
                                 clear_m=loop_barrier(params).onset)

    def stage(builder, velocity, coordinates, objective):
        escape = builder.AddNamedSystem("stall_escape", StallEscape(escape_params, period_sec=period))
        builder.Connect(velocity, escape.GetInputPort("velocity_in"))
        builder.Connect(coordinates, escape.GetInputPort("viewsphere_coordinates"))
        builder.Connect(objective.GetOutputPort("objective"), escape.GetInputPort("objective"))
        return escape.GetOutputPort("velocity")
    return stage


def make_optimizer(params: RecognitionParams, period, seed, az0, el0, el_limits, az_half):
    """The optimizer system ``params.optimizer`` names, named after it (angles in rad)."""
    if params.optimizer == "nn_esc":
        optimizer = NnEsc(params.nn_esc, period_sec=period, seed=seed)
    elif params.optimizer == "perturbation_esc":
        optimizer = PerturbationEsc(PerturbationEscParams(max_speed=params.speed), period_sec=period)
    elif params.optimizer == "random_walk":
        optimizer = RandomWalk(speed=params.speed, period_sec=period, seed=seed, initial_heading=np.pi)
    elif params.optimizer == "viewpoint_sweep":
        points = sweep_viewpoints(az0, el0, azimuth_span=0.8 * az_half, elevation_limits=el_limits)
        optimizer = ViewpointSweep(viewpoints=points, radius=params.radius, speed=params.speed, period_sec=period)
    else:
        optimizer = Passive()
    optimizer.set_name(params.optimizer)
    return optimizer
