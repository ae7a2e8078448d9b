"""Parameters and status values of the EFD grasp search (:mod:`av_drake.perception.efd_grasp`).

Kept apart so the search module stays readable; import them from either module.
"""

from dataclasses import dataclass

import numpy as np

from av_drake._checks import is_integer, is_real, plain_numbers


class GraspStatus:
    """Values of :attr:`Grasp.status` (plain strings, so they survive copying and JSON)."""

    OK = "ok"
    EMPTY = "empty"
    TOUCHES_BORDER = "touches_border"
    TOO_FEW_POINTS = "too_few_points"
    DEGENERATE = "degenerate"
    NO_FORCE_CLOSURE = "no_force_closure"
    NO_ACCESS = "no_accessible_grasp"
    NO_CLEARANCE = "no_clearance"
    NOT_COMPUTED = "not_computed"


@dataclass(frozen=True)
class EfdGraspParams:
    """Parameters of :func:`synthesize_grasp`.

    Attributes
    ----------
    order : int
        Number of EFD harmonics.  Low orders smooth the pixel staircase of the contour; high
        orders follow small concavities (and noise).
    mu : float
        Coulomb friction coefficient of the finger contacts, >= 0.
    n_samples : int
        Contour parameter samples searched; all ``n_samples * (n_samples - 1) / 2`` pairs are
        tested.
    max_width_px : float or None
        Gripper maximum opening (pixels); None means unlimited.  Use :func:`metres_to_pixels`
        for an opening in metres.
    min_width_px : float
        Contact pairs closer than this (pixels) are ignored.
    min_contour_points : int
        Contours with fewer distinct points give an invalid grasp with status
        ``too_few_points``.
    normalize_curvature : bool
        False: quality in 1 / pixel, the paper's sum of curvatures.  True: curvature times the
        equivalent radius ``sqrt(|area| / pi)`` of the EFD contour, a dimensionless quality
        that does not change with the object's size in the image (a disc scores -2).
    check_access : bool
        Also require that each finger can reach its contact: the ray from a contact away from
        the other contact, along the closing line, must not cross the contour again.
    reject_border : bool
        A mask touching the image border (the object is cut off) gives an invalid grasp with
        status ``touches_border``.
    border_margin_px : int
        Distance to the border (pixels) that counts as touching.
    invalid_quality : float
        Quality reported for an invalid grasp; choose it below the qualities expected of valid
        grasps (the default, -1 / pixel, is below a disc of radius 2 px).
    concavity_weight, max_concavity : float, float or None
        The paper's term is ``concavity_weight * -(kappa_1 + kappa_2)``, clipped to
        ``[-max_concavity, max_concavity]`` (None: not clipped): the cap stops a sharp corner
        of the contour (a spike of the curvature, e.g. where a thin stem meets a foot) from
        outweighing everything else, and bounds the quality of valid grasps from below so an
        ``invalid_quality`` below ``-max_concavity * concavity_weight - offset_weight * 3`` is
        below every valid grasp.
    margin_weight : float
        Weight of the force-closure margin ``m = (min(cos a_1, cos a_2) - cos(atan mu)) /
        (1 - cos(atan mu))`` in [0, 1], a_i the angle between the closing line and the inward
        normal at contact i: 1 for an antipodal pair, 0 at the edge of a friction cone
        (a grasp near the edge slips under any disturbance).
    offset_weight : float
        Weight of the penalty ``-e``, e the distance of the contour's centroid (the EFD DC
        term) from the closing line in equivalent radii ``sqrt(|area| / pi)``: gravity's
        torque about the line through two contacts grows with it (no object model: the
        silhouette's centroid stands for the centre of mass).
    infeasibility_weight : float
        0 (default): every invalid grasp scores ``invalid_quality``, a plateau on which a
        model-free search finds no slope.  > 0: an invalid grasp scores ``invalid_quality -
        infeasibility_weight * v`` with ``v`` in [0, 1] how far the nearest candidate is from
        executable: for ``no_force_closure`` with antipodal pairs that are only too wide,
        ``(d_min - max_width) / max_width`` (d_min the narrowest such pair); for
        ``no_clearance``, the tips' shortfall from the pair filter's ``shortfall`` (if it has
        one, see :func:`~av_drake.perception.efd_grasp_system.clearance_filter`); 0 for
        ``no_accessible_grasp`` (a pair exists, a finger is blocked); 1 for every other
        invalid frame (empty, cut off, no antipodal pair at all).  Every invalid grasp stays
        at or below ``invalid_quality``, hence below every valid one.
    The default weights (1, None, 0, 0) are the paper's quality, the sum of concavities.
    The grasping runs use ``max_concavity=4, margin_weight=2, offset_weight=2``,
    ``invalid_quality=-10`` and ``infeasibility_weight=10``
    (:class:`~av_drake.grasping.params.GraspingParams`).
    """

    order: int = 12
    mu: float = 0.5
    n_samples: int = 256
    max_width_px: float | None = None
    min_width_px: float = 2.0
    min_contour_points: int = 20
    normalize_curvature: bool = False
    check_access: bool = True
    reject_border: bool = True
    border_margin_px: int = 0
    invalid_quality: float = -1.0
    concavity_weight: float = 1.0
    max_concavity: float | None = None
    margin_weight: float = 0.0
    offset_weight: float = 0.0
    infeasibility_weight: float = 0.0

    def __post_init__(self):
        plain_numbers(self)
        if not is_integer(self.order) or self.order < 1:
            raise ValueError(f"order must be an integer >= 1, got {self.order!r}")
        if not (np.isfinite(self.mu) and self.mu >= 0.0):
            raise ValueError(f"mu must be finite and >= 0, got {self.mu!r}")
        if not is_integer(self.n_samples) or self.n_samples < 8:
            raise ValueError(f"n_samples must be an integer >= 8, got {self.n_samples!r}")
        if not (np.isfinite(self.min_width_px) and self.min_width_px >= 0.0):
            raise ValueError(f"min_width_px must be finite and >= 0, got {self.min_width_px!r}")
        if self.max_width_px is not None and not (
            np.isfinite(self.max_width_px) and self.max_width_px > self.min_width_px
        ):
            raise ValueError(
                f"max_width_px must be None or finite and > min_width_px={self.min_width_px!r}, "
                f"got {self.max_width_px!r}"
            )
        if not is_integer(self.min_contour_points) or self.min_contour_points < 3:
            raise ValueError(
                f"min_contour_points must be an integer >= 3, got {self.min_contour_points!r}"
            )
        if not is_integer(self.border_margin_px) or self.border_margin_px < 0:
            raise ValueError(
                f"border_margin_px must be an integer >= 0, got {self.border_margin_px!r}"
            )
        if not np.isfinite(self.invalid_quality):
            raise ValueError(f"invalid_quality must be finite, got {self.invalid_quality!r}")
        for name in ("concavity_weight", "margin_weight", "offset_weight", "infeasibility_weight"):
            v = getattr(self, name)
            if not (is_real(v) and np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if self.max_concavity is not None and not np.isfinite(self.max_concavity):
            raise ValueError(f"max_concavity must be None or finite, got {self.max_concavity!r}")
