"""Parameters of one active-grasping run (:class:`GraspingParams`) and the protocol's poses."""

import dataclasses as dc
import math

from av_drake.control.nn_esc import NnEscParams
from av_drake.control.objective import ObjectiveParams
from av_drake.perception.efd_grasp import EfdGraspParams
from av_drake.perception.efd_grasp_system import FingerClearance
from av_drake.station.grasp_station import GRIPPER_MAX_WIDTH, GraspStationParams
from av_drake._checks import is_integer, is_real, plain_numbers

#: The optimizers of a grasping run: NN-ESC, the passive baseline (the initial view), or a
#: random walk at NN-ESC's speed for the same budget (then back to its best view).
OPTIMIZERS = ("nn_esc", "passive", "random_walk")
#: Older names still accepted (the passive baseline was called "none").
OPTIMIZER_ALIASES = {"none": "passive"}
GRASP_VIEWS = ("best", "final")

# Fixed initial robot poses (``--initial-views fixed``): viewsphere (azimuth offset,
# elevation) in degrees, as the paper's two poses 60 deg apart about the camera's x axis (a
# high view and a low side view; the ceiling grasp cell reaches elevations 10 ... 80 deg).
INITIAL_POSES_DEG = ((0.0, 75.0), (0.0, 15.0))

#: The search's time cap (simulated s). The paper stops after one NN-ESC cycle and has no
#: cap; this one only ends a search that has not completed a cycle (or has found no grasp of
#: acceptable quality) by then. At U = 2 cm/s it is 1.8 m along the sphere, about three
#: crossings of the search region's diagonal (120 deg of azimuth by 70 deg of elevation at
#: 0.35 m): a search started at a corner of the region has time to zig-zag to the far one.
#: 40 s (the earlier value) cut 3 of 6 table-tennis-racket searches off before any view with
#: a grasp (``results/grasping/at_f40cc9e``; 90 s: ``at_e0642d4``).
SEARCH_BUDGET_SEC = 90.0


@dc.dataclass
class GraspingParams:
    """Parameters of one active-grasping run (the scenario says which world).

    Angles in degrees, lengths in m, times in s.  ``initial_pose`` selects the camera's start
    on the viewsphere from ``INITIAL_POSES_DEG`` (azimuth offset from ``initial_azimuth_deg``,
    elevation).  ``optimize_budget_sec`` ends the search if no NN-ESC cycle has completed
    by then; ``min_cycles`` is the number of cycles that ends it (the paper: one), once a
    grasp of quality at least ``accept_quality`` has been seen (the paper stops after one
    cycle whatever it found; here a cycle that climbed from views with no grasp only to a
    grasp of negative quality, whose centroid offset outweighs its concavity and closure
    terms, searches on within the budget).
    ``grasp_view``: "final" grasps from the view where the search stopped; "best" (default)
    first returns to the view of the highest filtered quality seen during the search (a
    cycle only ends once the objective has dropped by Delta below its peak, so the final
    view is by construction worse than the best one).
    """

    optimizer: str = "nn_esc"  # or "passive" (alias "none"): grasp from the initial view, or "random_walk"
    optimize_budget_sec: float = SEARCH_BUDGET_SEC
    min_cycles: int = 1
    accept_quality: float = 0.0
    grasp_view: str = "best"
    loop_hz: float = 7.0
    motion_hz: float = 50.0
    radius: float = 0.35
    initial_azimuth_deg: float = 180.0
    initial_pose: int = 0
    initial_view: tuple | None = None  # (azimuth, elevation) deg: replaces initial_pose's view
    elevation_limits_deg: tuple = (10.0, 80.0)
    azimuth_half_range_deg: float = 60.0
    nn_esc: NnEscParams = dc.field(default_factory=NnEscParams.grasping)
    objective: ObjectiveParams = dc.field(default_factory=ObjectiveParams)
    grasp: EfdGraspParams = dc.field(default_factory=lambda: EfdGraspParams(
        normalize_curvature=True, max_concavity=4.0, margin_weight=2.0, offset_weight=2.0, invalid_quality=-10.0,
        infeasibility_weight=10.0))
    quality_time_constant: float = 1.0  # low-pass filter of the compressed f_g (s)
    max_opening: float = 0.085  # the widest grasp (m): plus pregrasp_margin, within the gripper's opening
    min_opening: float = 0.012  # the narrowest grasp accepted (m): thinner parts slip between the fingers
    pregrasp_margin: float = 0.03  # the fingers approach open to the grasp width plus this (m)
    max_backoff: float = 0.015  # the grasp centre may move back this far (m) for the tips to clear the turntable
    standoff: float = 0.10
    approach_speed: float = 0.05
    move_speed: float = 0.10
    turn_speed: float = 1.0  # rad/s
    lift_height: float = 0.10
    lift_speed: float = 0.05
    close_sec: float = 1.0
    hold_sec: float = 2.0
    settle_sec: float = 0.3
    tip_clearance: float = 0.008  # finger tips stay this far above the support plane (else rejected)
    success_height: float = 0.05
    success_slip: float = 0.02
    drop_depth: float = 0.05  # the run ends (failed) once the object is this far below the turntable top
    station: GraspStationParams = dc.field(default_factory=GraspStationParams)

    def __post_init__(self):
        plain_numbers(self)
        self.optimizer = OPTIMIZER_ALIASES.get(self.optimizer, self.optimizer)
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r}; use one of {OPTIMIZERS}")
        if self.grasp_view not in GRASP_VIEWS:
            raise ValueError(f"unknown grasp_view {self.grasp_view!r}; use one of {GRASP_VIEWS}")
        for name in ("loop_hz", "motion_hz", "radius", "max_opening", "standoff", "approach_speed",
                     "move_speed", "turn_speed", "lift_height", "lift_speed", "close_sec", "hold_sec",
                     "success_height", "success_slip", "drop_depth"):
            v = getattr(self, name)
            if not (is_real(v) and math.isfinite(v) and v > 0):
                raise ValueError(f"GraspingParams.{name} must be finite and > 0, got {v!r}")
        for name in ("optimize_budget_sec", "settle_sec", "tip_clearance", "quality_time_constant", "min_opening",
                     "pregrasp_margin", "max_backoff"):
            v = getattr(self, name)
            if not (is_real(v) and math.isfinite(v) and v >= 0):
                raise ValueError(f"GraspingParams.{name} must be finite and >= 0, got {v!r}")
        if not (is_real(self.accept_quality) and math.isfinite(self.accept_quality)):
            raise ValueError(f"GraspingParams.accept_quality must be finite, got {self.accept_quality!r}")
        if not is_integer(self.min_cycles) or self.min_cycles < 1:
            raise ValueError(f"GraspingParams.min_cycles must be an integer >= 1, got {self.min_cycles!r}")
        if self.initial_pose not in range(len(INITIAL_POSES_DEG)):
            raise ValueError(f"GraspingParams.initial_pose must be one of "
                             f"{list(range(len(INITIAL_POSES_DEG)))}, got {self.initial_pose!r}")
        if not self.min_opening < self.max_opening:
            raise ValueError(f"GraspingParams.min_opening must be below max_opening {self.max_opening!r}, "
                             f"got {self.min_opening!r}")
        if not self.max_opening + self.pregrasp_margin <= GRIPPER_MAX_WIDTH + 1e-12:
            raise ValueError(f"GraspingParams.max_opening + pregrasp_margin must fit the gripper's opening "
                             f"{GRIPPER_MAX_WIDTH}, got {self.max_opening!r} + {self.pregrasp_margin!r}")
        if self.initial_view is not None and not (
                len(self.initial_view) == 2 and all(math.isfinite(float(v)) for v in self.initial_view)):
            raise ValueError(f"GraspingParams.initial_view must be two finite numbers (azimuth, elevation, deg) "
                             f"or left out, got {self.initial_view!r}")
        lo, hi = self.elevation_limits_deg
        el0 = self.initial_view_deg()[1]
        if not -89 < lo < el0 < hi < 89:
            where = "GraspingParams.initial_view" if self.initial_view is not None else "the initial pose's view"
            raise ValueError(f"the initial elevation {el0!r} deg ({where}) must lie strictly inside the elevation "
                             f"limits {self.elevation_limits_deg!r} (need -89 < lower < elevation < upper < 89)")

    @property
    def approach_opening(self) -> float:
        """The widest the fingers open on the approach (m): ``max_opening + pregrasp_margin``.
        ``max_opening`` bounds the width between the two contact points the image measures (a
        chord of a cylinder seen from above is narrower than its diameter); an object wider
        than the approach opening in every direction fits between the open fingers nowhere."""
        return self.max_opening + self.pregrasp_margin

    def finger_clearance(self) -> FingerClearance:
        """The approach-clearance check of the scorer and the executor (the gripper model's
        finger geometry: tips 2 cm beyond the grasp centre, 1 cm thick, 2.2 cm wide)."""
        return FingerClearance(clearance=self.tip_clearance, reach=0.02, half_width=0.011, thickness=0.01,
                               pregrasp_margin=self.pregrasp_margin, max_opening=GRIPPER_MAX_WIDTH,
                               max_backoff=self.max_backoff)

    def search_budget_sec(self) -> float:
        """How long the viewpoint search may run: 0 for the passive baseline."""
        return 0.0 if self.optimizer == "passive" else self.optimize_budget_sec

    def initial_view_deg(self) -> tuple:
        """(azimuth, elevation) of the initial camera view, degrees."""
        if self.initial_view is not None:
            return float(self.initial_view[0]), float(self.initial_view[1])
        d_az, el = INITIAL_POSES_DEG[self.initial_pose]
        return self.initial_azimuth_deg + d_az, el
