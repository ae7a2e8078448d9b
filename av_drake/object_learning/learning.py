"""Learning one object by manipulation on the iiwa station (Ude et al. 2008, Sec. 3-4).

:func:`learn_scan` does what the robot does for one object, in the paper's order:

1. **Background** (eqs. 9-10): the arm moves out of view (``LearningParams.away_poses``,
   two postures leaning back to either side; the robot checks with its own geometry and
   the hand-eye estimate that its hand is out of the image, else ``ValueError``) and frames
   of the empty scene are gathered.  The arm's upper links stay in view in each posture;
   every pixel takes its statistics from a posture whose projected arm does not cover it
   (both postures leave only the base and shoulder, which the arm mask excludes anyway).
2. **Hand** (eq. 11): the empty hand is shown to the camera at the home posture (a station
   whose held object is shrunk to 1/1000, i.e. absent) and the hand colour mixture is
   fitted to the pixels of the hand's geometry projected through the estimated camera.
3. **Object in the hand** (the scan's station; the grasp drawn with ``scenario.seed``): the
   first frame must show an object to the segmenter (:func:`check_object_found`), else the
   background was learned with the object in view and ``ValueError`` says so.
4. **Centre and scan** (Sec. 2, strategy 3): the servo runs on the EM segmenter's centre
   and size (``EmObjectFeature``), the arm's pixels excluded by ``ArmMaskProjector``,
   disparity from the stereo pair by SGBM (``disparity="depth"``: the documented shortcut),
   cross-checked for the background model and the segmenter, the left pass for the arm
   mask's depth test (``LearningParams.sgbm``).
5. **Snapshots** (Sec. 4): at evenly spaced frames of the scan the image is warped by the
   EM ellipse (centre and covariance) and described by Gabor jets; the same frames are
   also warped by the ellipse of Drake's label image (the stand-in for the paper's views
   "detected by colour", and the reference of the IoU, for scoring only).

Static rendered frames are identical, so a few frames (``background_frames``) stand for the
paper's 10 s of video.
"""

from __future__ import annotations

import dataclasses as dc
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from av_drake.control.image_jacobian_servo import ImageJacobianServoParams
from av_drake.object_learning.hand_eye import empty_hand_scenario
from av_drake.object_learning.learning_systems import (
    ArmMaskProjector, DepthDisparity, EmObjectFeature, HandRegionEmSegmenter, RegionHandModel, SnapshotRecorder,
    StereoDisparity, hand_mask)
from av_drake.object_learning.robot_geometry import posed_shapes, project_shapes, robot_shapes
from av_drake.object_learning.loop import ObservationParams, build_observation_diagram, intrinsics, simulate
from av_drake.object_learning.scanning import ScanParams
from av_drake.perception.background_model import BackgroundAccumulator, BackgroundModel, BackgroundParams, smooth
from av_drake.perception.em_segmenter import EmParams, segment
from av_drake.perception.gabor_jets import COLOUR_BINS, GaborJets, GaborParams, snapshot_colour, warp_snapshot
from av_drake.perception.gabor_recognizer import ellipse_from_mask
from av_drake.perception.hand_model import HandColourModel, HandModelParams, learn_hand_model
from av_drake.perception.stereo import SgbmParams, disparity_from_depth, disparity_pair
from av_drake.station.station import MakeStation

DISPARITY_SOURCES = ("sgbm", "depth")


@dataclass(frozen=True)
class LearningParams:
    """How one object is learned (see the module notes).

    Attributes
    ----------
    away_poses : iiwa joint positions that take the hand (and what it holds) out of view.
    background_frames, hand_frames : frames gathered for each model (per away posture).
    disparity : "sgbm" (the stereo pair, default) or "depth" (``f B / Z`` shortcut).
    sgbm : matcher settings; ``num_disparities`` is raised to cover objects ``nearest_m`` from
        the camera (``f B / nearest_m``, a multiple of 16) for the station's camera.  By
        default cross-checked (left-right consistency, 1 px), with the search range padded and
        the pair's contrast stretched (dim light; :class:`~av_drake.perception.stereo.SgbmParams`): the
        background model and the segmenter get the checked disparity, the arm mask's test the left pass.
    held_object_reach_m : how much nearer to the camera than the grasp point the held object's
        surface may be; the servo keeps the grasp point ``nearest_m + held_object_reach_m``
        from the estimated camera (``ImageJacobianServoParams.min_distance_m``), so the object
        stays in the stereo matcher's range whatever size it shows.
    background, hand, em : the perception models' parameters.  The mask: holes filled (pixels
        under the arm mask or taken by the hand process inside the object's outline), grown
        by 1 px into the hand's border band, thresholded at ``P(u | Theta_o) > 0.3`` (a pixel
        the object process explains best among four need not have half the posterior; the mask only,
        EM's centre and covariance do not depend on it), its 2 px edge band (the 1 px smoothing's
        reach) decided again by unsmoothed colour (``EmParams.boundary_px``).
    arm_dilate_px, arm_disparity_margin_px : ``ArmMaskProjector`` settings.
    arm_front_trim_px : the arm mask's ``front_trim_px``
        (:func:`~av_drake.object_learning.robot_geometry.depth_arm_mask`); None: half the
        matcher's block (``sgbm.block_size // 2``) with ``disparity="sgbm"``, 0 with ``"depth"``.
    hand_region_dilate_px : dilation of the hand's projection, the hand process's region.
    hand_out_of_view_fraction : an away posture must keep the hand's projection this far
        outside the image (a fraction of the image height).
    min_label_pixels : frames whose label-image object has fewer pixels are not scored.
    gabor : window and jets (Sec. 4).
    augment_rotations_deg : a training scan (``learn_scan(augment=True)``) also keeps each
        snapshot warped with its ellipse's axes turned by these angles (the sign of the
        major axis is arbitrary, 180; small errors of its direction): more training views of
        the same frames, so that the classifier does not rely on the ellipse's orientation.
    keep_windows : also keep every snapshot's warped grey window and its inside mask, of both
        segmentations (diagnostics, offline feature experiments: about 40 kB a view).
    """

    away_poses: tuple = ((0.7, -0.9, 0.0, -0.9, 0.0, -0.8, 0.0), (-0.7, -0.9, 0.0, -0.9, 0.0, -0.8, 0.0))
    background_frames: int = 4
    hand_frames: int = 3
    disparity: str = "sgbm"
    sgbm: SgbmParams = field(default_factory=lambda: SgbmParams(cross_check_px=1.0, pad_search_range=True,
                                                                stretch_contrast=True))
    nearest_m: float = 0.25
    held_object_reach_m: float = 0.12
    background: BackgroundParams = field(default_factory=BackgroundParams)
    hand: HandModelParams = field(default_factory=HandModelParams)
    em: EmParams = field(default_factory=lambda: EmParams(fill_holes=True, hand_border_px=1, mask_threshold=0.3, boundary_px=2))
    arm_dilate_px: int = 3
    hand_region_dilate_px: int = 5
    arm_disparity_margin_px: float = 2.0
    arm_front_trim_px: int | None = None
    hand_out_of_view_fraction: float = 0.1
    min_label_pixels: int = 30
    gabor: GaborParams = field(default_factory=GaborParams)
    augment_rotations_deg: tuple = (180.0,)
    keep_windows: bool = False

    def __post_init__(self):
        if self.disparity not in DISPARITY_SOURCES:
            raise ValueError(f"disparity must be one of {DISPARITY_SOURCES}, got {self.disparity!r}")
        if not self.away_poses:
            raise ValueError("away_poses must hold at least one posture")
        if self.background_frames < 2 or self.hand_frames < 1:
            raise ValueError(f"background_frames >= 2 and hand_frames >= 1 required, got "
                             f"{self.background_frames}, {self.hand_frames}")


# ----------------------------------------------------------------------------- frames
def stereo_fb(station) -> float:
    """``f B`` (px m) of the station's stereo pair."""
    return float(station.camera_info.focal_x() * station.scenario.stereo_baseline_m)


def sgbm_for(station, params: LearningParams) -> SgbmParams:
    """``params.sgbm`` with enough disparities for objects ``params.nearest_m`` away."""
    need = int(16 * np.ceil(stereo_fb(station) / params.nearest_m / 16.0))
    return dc.replace(params.sgbm, num_disparities=max(params.sgbm.num_disparities if need <= 0 else need, 16))


def render_frame(station, context, params: LearningParams, with_raw: bool = False):
    """(colour (H, W, 3) uint8, disparity (H, W) float32) of the station's current state;
    ``with_raw``: also the disparity before the cross check (see ``LearningParams.sgbm``)."""
    color = station.GetOutputPort("camera.color_image").Eval(context).data[..., :3].copy()
    if params.disparity == "depth":
        depth = station.GetOutputPort("camera.depth_image").Eval(context).data[..., 0]
        disp = raw = disparity_from_depth(depth, station.camera_info.focal_x(), station.scenario.stereo_baseline_m)
    else:
        right = station.GetOutputPort("camera_right.color_image").Eval(context).data[..., :3]
        raw, disp = disparity_pair(color, right, sgbm_for(station, params))
    return (color, disp, raw) if with_raw else (color, disp)


def hand_out_of_view(station, q, X_WC, margin_px: float) -> bool:
    """True when the hand's projection through the estimated camera stays ``margin_px`` outside the image."""
    plant = station.plant
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, np.asarray(q, float))
    info = station.camera_info
    w, h = info.width(), info.height()
    m = int(np.ceil(margin_px))
    fx, fy, cx, cy = intrinsics(info)
    K = (fx, fy, cx + m, cy + m)  # the image with a margin on every side
    mask = project_shapes(posed_shapes(plant, pc, robot_shapes(station, part="hand")), X_WC, K,
                          (w + 2 * m, h + 2 * m))
    return not mask.any()


# ----------------------------------------------------------------------------- models
def learn_background_away(station, X_WC, params: LearningParams):
    """Background model (eqs. 9-10) with the arm in the away postures; also returns one frame.

    Raises ValueError when a posture leaves the hand in view, or from the learner (frames not static).
    """
    K = intrinsics(station.camera_info)
    context = station.CreateDefaultContext()
    projector = ArmMaskProjector(station, X_WC, K, stereo_fb=None, dilate_px=params.arm_dilate_px)
    models, covered, first = [], [], None
    for k, q in enumerate(params.away_poses):
        q = np.asarray(q, float)
        if q.shape != station.home_q.shape:
            raise ValueError(f"away_poses[{k}] has {q.size} joint positions, the arm {station.home_q.size}")
        if not hand_out_of_view(station, q, X_WC, params.hand_out_of_view_fraction * station.camera_info.height()):
            raise ValueError(f"away_poses[{k}] = {q.tolist()} leaves the hand in the camera's view: "
                             f"the background must be learned with the object out of view")
        station.set_joint_positions(context, q)
        acc = BackgroundAccumulator(params.background)
        for _ in range(params.background_frames):
            color, disp = render_frame(station, context, params)
            acc.add(color, disp)
        first = color if first is None else first
        models.append(acc.model())
        covered.append(projector.mask(q))
    return merge_backgrounds(models, covered), first


def merge_backgrounds(models, covered) -> BackgroundModel:
    """Per pixel, the first model whose arm mask (H, W) bool does not cover it (else the first)."""
    pick = np.zeros(models[0].shape, int)
    free = np.zeros(models[0].shape, bool)
    for k, c in enumerate(covered):
        take = ~c & ~free
        pick[take] = k
        free |= ~c

    def choose(name):
        stack = np.stack([getattr(m, name) for m in models])
        return np.take_along_axis(stack, pick.reshape((1,) + pick.shape + (1,) * (stack.ndim - 3)), 0)[0]

    names = ["chroma_mean", "chroma_inv_cov", "chroma_scale", "disparity_mean", "disparity_valid"]
    if models[0].uses_value:
        names += ["value_mean", "value_inv_std"]
    return BackgroundModel(**{n: choose(n) for n in names}, params=models[0].params)


def learn_hand(scenario, X_WC, params: LearningParams, folder) -> HandColourModel:
    """Hand colour model (eq. 11) from the empty hand at the home posture (see the module notes)."""
    station = MakeStation(empty_hand_scenario(scenario, folder))
    context = station.CreateDefaultContext()
    frames = [render_frame(station, context, params)[0] for _ in range(params.hand_frames)]
    mask = hand_mask(station, station.home_q, X_WC, intrinsics(station.camera_info))
    hp = dc.replace(params.hand, blur_sigma=params.background.blur_sigma)
    return learn_hand_model(frames, mask, hp)


def check_object_found(color, disparity, background, hand, params: EmParams, arm=None) -> None:
    """ValueError when the segmenter finds no object in the first frame with the object in the hand."""
    seg = segment(color, disparity, background, hand, None, arm, params)
    if not seg.estimate.present:
        raise ValueError("the EM segmenter finds no object in the hand against the learned background "
                         "(object weight %.3f): was the object in view while the background was learned?"
                         % seg.estimate.weights[2])


def _projector(station, X_WC, K, params: LearningParams, part: str) -> ArmMaskProjector:
    """The arm mask (``part="arm"``) or the hand region (``"hand"``) of the station's robot."""
    dilate = params.arm_dilate_px if part == "arm" else params.hand_region_dilate_px
    trim = params.arm_front_trim_px
    if trim is None:  # SGBM fattens a near surface by up to half its block; the depth shortcut does not
        trim = params.sgbm.block_size // 2 if params.disparity == "sgbm" else 0
    return ArmMaskProjector(station, X_WC, K, stereo_fb=stereo_fb(station), dilate_px=dilate,
                            disparity_margin_px=params.arm_disparity_margin_px, part=part, front_trim_px=trim)


# ----------------------------------------------------------------------------- the scan
@dataclass
class ScanSnapshots:
    """What one scan produced.

    ``em_features`` (N, D) float16 with ``em_valid`` (N,) bool (the EM found the object),
    ``label_features`` (N, D) float16 with ``label_valid``; ``em_features_aug``,
    ``label_features_aug`` (N, A, D) float16 the same views turned by the A angles of
    ``LearningParams.augment_rotations_deg`` (A = 0 without augmentation); ``iou`` (F,) per scanned frame
    with a visible object; ``present`` (F,) bool; ``view_dirs`` (N, 3) the camera's direction
    in the object's frame at each view (true kinematics, for scoring only); ``warped`` (k, 120, 160) uint8 EM windows
    for Fig. 6; ``stages`` the images of Fig. 4; ``summary`` numbers for the results line;
    ``em_ellipse``, ``label_ellipse`` (N, 5) each view's ellipse ``(u, v, S_uu, S_uv, S_vv)``
    (NaN where invalid) and ``view_iou`` (N,) the EM mask's IoU at each view (NaN: object not
    visible), for diagnostics; ``windows`` (only with ``LearningParams.keep_windows``):
    ``{em,label}_window`` (N, 120, 160) uint8 and ``{em,label}_inside`` (N, 120, 160) bool.
    """

    em_features: np.ndarray
    em_valid: np.ndarray
    label_features: np.ndarray
    label_valid: np.ndarray
    em_features_aug: np.ndarray
    label_features_aug: np.ndarray
    iou: np.ndarray
    present: np.ndarray
    view_dirs: np.ndarray
    warped: np.ndarray
    stages: dict
    summary: dict
    em_ellipse: np.ndarray | None = None
    label_ellipse: np.ndarray | None = None
    view_iou: np.ndarray | None = None
    windows: dict = field(default_factory=dict)
    em_colour: np.ndarray | None = None
    label_colour: np.ndarray | None = None

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, em_features=self.em_features, em_valid=self.em_valid, label_features=self.label_features,
                 label_valid=self.label_valid, em_features_aug=self.em_features_aug,
                 label_features_aug=self.label_features_aug, iou=self.iou, present=self.present, view_dirs=self.view_dirs,
                 warped=self.warped,
                 **{k: v for k, v in (("em_ellipse", self.em_ellipse), ("label_ellipse", self.label_ellipse),
                                      ("view_iou", self.view_iou), ("em_colour", self.em_colour),
                                      ("label_colour", self.label_colour)) if v is not None},
                 **self.windows, **{f"stage_{k}": v for k, v in self.stages.items()})
        return path


def _view_direction_fn(station):
    """q -> unit direction (3,) from the held object's centre to the true camera, in the object frame."""
    from av_drake.station.objects import mesh_bounds, object_body_name

    plant = station.plant
    body = plant.GetBodyByName(object_body_name(station.object_spec))
    lo, hi = mesh_bounds(station.object_spec)
    center = 0.5 * (lo + hi)
    p_WC = station.camera_pose(station.home_q).translation()
    pc = plant.CreateDefaultContext()

    def view(q):
        plant.SetPositions(pc, q)
        X_WO = body.EvalPoseInWorld(pc)
        v = X_WO.rotation().inverse().multiply(p_WC - X_WO.multiply(center))
        return v / np.linalg.norm(v)

    return view


def _iou(a, b) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def snapshot_frames(n_frames: int, num_views: int, view_phase: float = 0.0) -> np.ndarray:
    """Sorted distinct frame indices (<= num_views) of the snapshots: evenly spread over
    ``n_frames``, shifted by ``view_phase`` in [0, 1) of their spacing (clipped to the scan)."""
    if not 0.0 <= view_phase < 1.0:
        raise ValueError(f"view_phase must be in [0, 1), got {view_phase!r}")
    last = max(n_frames - 1, 0)
    picks = np.linspace(0, last, num_views) + view_phase * last / max(num_views - 1, 1)
    return np.unique(np.clip(np.round(picks), 0, last).astype(int))


def learn_scan(scenario, X_WC, *, num_views: int, scan_sec: float = 60.0, params: LearningParams = LearningParams(),
               scan: ScanParams | None = None, work_dir, num_warped: int = 4, augment: bool = False,
               view_phase: float = 0.0) -> ScanSnapshots:
    """Steps 1-5 of the module notes for ``scenario``'s object; ``num_views`` snapshots evenly
    spread over a scan of ``scan_sec`` (strategy 3, after the centring phase; every camera
    frame is segmented, the EM tracks from frame to frame).  ``augment``: also the turned
    views of ``params.augment_rotations_deg`` (for a training scan).  ``view_phase`` in
    [0, 1): the snapshots are shifted by this fraction of their spacing (scans of one object
    under several lights then take their views between each other's).
    """
    rate = scenario.camera.rate_hz
    if num_views < 1 or num_views > int(round(scan_sec * rate)):
        raise ValueError(f"num_views must be in [1, scan_sec * rate = {int(round(scan_sec * rate))}], got {num_views}")
    snapshot_frames(1, 1, view_phase)  # checks view_phase before the models are learned
    t0 = time.perf_counter()
    scan = scan or ScanParams(max_duration_sec=scan_sec, min_reversals=10 ** 6, stall_sec=0.0)
    station0 = MakeStation(scenario)
    K = intrinsics(station0.camera_info)
    background, background_frame = learn_background_away(station0, X_WC, params)
    hand = learn_hand(scenario, X_WC, params, work_dir)
    ctx0 = station0.CreateDefaultContext()
    color0, disp0, raw0 = render_frame(station0, ctx0, params, with_raw=True)
    arm0, region0 = (_projector(station0, X_WC, K, params, part).mask(station0.home_q, raw0)
                     for part in ("arm", "hand"))
    check_object_found(color0, disp0, background, RegionHandModel(hand, region0), params.em, arm0)
    t_models = time.perf_counter() - t0

    n_frames = int(round(scan.max_duration_sec * rate))
    chosen = set(snapshot_frames(n_frames, num_views, view_phase).tolist())
    jets = GaborJets(dc.replace(params.gabor, colour_weight=0.0))  # grey jets; the colour block apart
    d = jets.num_features
    angles = tuple(float(a) for a in params.augment_rotations_deg) if augment else ()
    em_aug, lab_aug = [], []
    em_f, em_ok, lab_f, lab_ok, ious, present, warped, views = [], [], [], [], [], [], [], []
    em_ell, lab_ell, view_iou = [], [], []
    em_col, lab_col = [], []
    wins = {k: [] for k in ("em_window", "em_inside", "label_window", "label_inside")}
    blank = (np.zeros((params.gabor.height, params.gabor.width), np.uint8),
             np.zeros((params.gabor.height, params.gabor.width), bool))

    def keep_window(kind, image, center, cov, mask):
        if not params.keep_windows:
            return
        if image is None:
            g, inside = blank
        else:
            g, inside = warp_snapshot(image, center, cov, params.gabor, mask)
            g = np.clip(np.round(g), 0, 255).astype(np.uint8)
        wins[f"{kind}_window"].append(g)
        wins[f"{kind}_inside"].append(inside)
    stages = {"background": background_frame, "smoothed": smooth(background_frame, params.background.blur_sigma)}
    state = {"k": 0, "label": None}

    def keep(t, frame):
        if t < scan.start_sec - 1e-9 or state["k"] >= n_frames:
            return
        k = state["k"]
        state["k"] += 1
        truth = frame["label"] == state["label"]
        visible = truth.sum() >= params.min_label_pixels
        if visible:
            ious.append(_iou(frame["mask"], truth))
            present.append(frame["present"])
        if k not in chosen:
            return
        views.append(state["view"](frame["q"]))
        cov = frame["covariance"]
        view_iou.append(ious[-1] if visible else np.nan)
        c3 = np.asarray(cov, float).reshape(-1)
        em_ell.append(np.r_[frame["center"], c3[[0, 1, 3]] if c3.size == 4 else c3] if frame["present"]
                      else np.full(5, np.nan))
        keep_window("em", frame["color"] if frame["present"] else None, frame["center"], cov, frame["mask"])
        if frame["present"]:
            f = jets.snapshot_features(frame["color"], frame["center"], cov, frame["mask"])
            em_f.append(f.astype(np.float16))
            em_ok.append(True)
            em_aug.append([jets.snapshot_features(frame["color"], frame["center"], cov, frame["mask"],
                                                   rotate_deg=a).astype(np.float16)
                           for a in angles])
            em_col.append(snapshot_colour(frame["color"], frame["center"], cov, params.gabor, frame["mask"]))
            if len(warped) < num_warped:
                warped.append(np.clip(warp_snapshot(frame["color"], frame["center"], cov, params.gabor,
                                                    frame["mask"])[0], 0, 255)
                              .astype(np.uint8))
        else:
            em_f.append(np.zeros(d, np.float16))
            em_ok.append(False)
            em_aug.append([np.zeros(d, np.float16) for _ in angles])
            em_col.append(np.zeros(COLOUR_BINS, np.float32))
        ell = ellipse_from_mask(truth) if visible else None
        lab_ell.append(np.r_[ell[0], ell[1][0, 0], ell[1][0, 1], ell[1][1, 1]] if ell is not None else np.full(5, np.nan))
        keep_window("label", frame["color"] if ell is not None else None, *(ell or (None, None)), truth)
        if ell is not None:
            lab_f.append(jets.snapshot_features(frame["color"], *ell, truth).astype(np.float16))
            lab_ok.append(True)
            lab_aug.append([jets.snapshot_features(frame["color"], *ell, truth, rotate_deg=a).astype(np.float16) for a in angles])
            lab_col.append(snapshot_colour(frame["color"], *ell, params.gabor, truth))
        else:
            lab_f.append(np.zeros(d, np.float16))
            lab_ok.append(False)
            lab_aug.append([np.zeros(d, np.float16) for _ in angles])
            lab_col.append(np.zeros(COLOUR_BINS, np.float32))
        if len(em_ok) == max(1, len(chosen) // 2) and frame["present"]:
            stages.update(frame=frame["color"], center=frame["center"], covariance=cov, mask=frame["mask"],
                          label=truth)

    w, h = scenario.camera.width, scenario.camera.height
    period = 1.0 / rate

    def add_segmenter(builder, station):
        state["label"] = station.object_label
        if params.disparity == "sgbm":
            disp = builder.AddSystem(StereoDisparity(w, h, sgbm_for(station, params)))
            builder.Connect(station.GetOutputPort("camera.color_image"), disp.GetInputPort("left_image"))
            builder.Connect(station.GetOutputPort("camera_right.color_image"), disp.GetInputPort("right_image"))
        else:
            disp = builder.AddSystem(DepthDisparity(w, h, station.camera_info.focal_x(),
                                                    station.scenario.stereo_baseline_m))
            builder.Connect(station.GetOutputPort("camera.depth_image"), disp.get_input_port())
        disp.set_name("disparity")
        raw = disp.GetOutputPort("disparity_raw" if params.disparity == "sgbm" else "disparity")
        arm = builder.AddSystem(_projector(station, X_WC, K, params, "arm"))
        arm.set_name("arm_mask_projector")
        region = builder.AddSystem(_projector(station, X_WC, K, params, "hand"))
        region.set_name("hand_region_projector")
        em = builder.AddSystem(HandRegionEmSegmenter(background, hand, params.em, period_sec=period))
        em.set_name("em_segmenter")
        feature = builder.AddSystem(EmObjectFeature())
        rec = builder.AddSystem(SnapshotRecorder(w, h, period, keep, station.plant.num_positions()))
        state["view"] = _view_direction_fn(station)
        rec.set_name("snapshot_recorder")
        q = station.GetOutputPort("iiwa.position")
        builder.Connect(q, arm.GetInputPort("robot_position"))
        builder.Connect(raw, arm.GetInputPort("disparity"))
        builder.Connect(station.GetOutputPort("camera.color_image"), em.GetInputPort("color_image"))
        builder.Connect(disp.GetOutputPort("disparity"), em.GetInputPort("disparity"))
        builder.Connect(arm.GetOutputPort("arm_mask"), em.GetInputPort("arm_mask"))
        builder.Connect(q, region.GetInputPort("robot_position"))
        builder.Connect(raw, region.GetInputPort("disparity"))
        builder.Connect(region.GetOutputPort("arm_mask"), em.GetInputPort("hand_region"))
        for name in ("center", "size", "object_present"):
            builder.Connect(em.GetOutputPort(name), feature.GetInputPort(name))
        builder.Connect(station.GetOutputPort("camera.color_image"), rec.GetInputPort("color_image"))
        builder.Connect(station.GetOutputPort("camera.label_image"), rec.GetInputPort("label_image"))
        builder.Connect(q, rec.GetInputPort("robot_position"))
        for name in ("center", "covariance", "object_present", "object_mask"):
            builder.Connect(em.GetOutputPort(name), rec.GetInputPort(name))
        return feature

    servo = ImageJacobianServoParams(min_distance_m=params.nearest_m + params.held_object_reach_m)
    obs = build_observation_diagram(scenario, X_WC, ObservationParams(strategy=3, scan=scan, servo=servo),
                                    feature_builder=add_segmenter)
    record = simulate(obs, duration_sec=scan.start_sec + scan.max_duration_sec + 0.5 * period, release=True)
    iou = np.asarray(ious, float)
    f, tt = record.feature, record.times
    valid = f[:, 3] > 0.5
    at_start = valid & (tt <= scan.start_sec)
    centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    summary = {
        "initial_center_error_px": float(np.hypot(*(f[valid][0, :2] - centre))) if valid.any() else None,
        "centred_center_error_px": float(np.hypot(*(f[at_start][-1, :2] - centre))) if at_start.any() else None,
        "centred_size_ratio": float(f[at_start][-1, 2] / (obs.params.size_fraction * h)) if at_start.any() else None,
        "frames": int(state["k"]),
        "views": len(em_ok),
        "em_views": int(np.sum(em_ok)),
        "label_views": int(np.sum(lab_ok)),
        "mean_iou": float(iou.mean()) if iou.size else None,
        "present_fraction": float(np.mean(present)) if present else None,
        "coverage_fraction": record.summary(3)["coverage_fraction"],
        "models_sec": t_models,
        "scan_wall_sec": time.perf_counter() - t0 - t_models,
    }
    empty = np.zeros((0, d), np.float16)
    return ScanSnapshots(
        em_features=np.stack(em_f) if em_f else empty, em_valid=np.asarray(em_ok, bool),
        label_features=np.stack(lab_f) if lab_f else empty, label_valid=np.asarray(lab_ok, bool),
        em_features_aug=np.asarray(em_aug, np.float16).reshape(len(em_aug), len(angles), d),
        label_features_aug=np.asarray(lab_aug, np.float16).reshape(len(lab_aug), len(angles), d),
        iou=iou, present=np.asarray(present, bool), view_dirs=np.asarray(views, float).reshape(-1, 3),
        warped=np.stack(warped) if warped else np.zeros((0, params.gabor.height, params.gabor.width), np.uint8),
        stages={k: np.asarray(v) for k, v in stages.items()}, summary=summary,
        em_ellipse=np.asarray(em_ell, float).reshape(-1, 5), label_ellipse=np.asarray(lab_ell, float).reshape(-1, 5),
        view_iou=np.asarray(view_iou, float),
        em_colour=np.asarray(em_col, np.float16).reshape(-1, COLOUR_BINS),
        label_colour=np.asarray(lab_col, np.float16).reshape(-1, COLOUR_BINS),
        windows={k: np.asarray(v).reshape((-1, params.gabor.height, params.gabor.width)) for k, v in wins.items()}
        if params.keep_windows else {})

