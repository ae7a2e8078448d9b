"""Two-finger grasp synthesis on the elliptic-Fourier contour of a silhouette (pure numpy).

Calli, Wisse and Jonker (2011), "Grasping of unknown objects via curvature maximization using
active vision", and the seed paper's Sec. IV: the silhouette contour is described by elliptic
Fourier descriptors (:mod:`av_drake.perception.efd`); contact pairs on that contour that give a
force-closure grasp for two frictional point contacts are searched for the pair that is most
concave, and the grasp quality is the sum of the curvature of the two grasp points.

Quality sign convention
-----------------------
:func:`efd.curvature` is positive on convex parts and negative on concave parts.  The paper
prefers concave grasp points (a neck, a handle's root, the waist of a bottle), so the quality is
the sum of the two points' **concavity**, ``Q = -(kappa_1 + kappa_2)`` (1 / pixel, optionally
made dimensionless, see :class:`EfdGraspParams`).  A concave neck therefore scores positive,
flat sides score about 0, and the grasp of a convex shape scores negative (-2 / r for a disc of
radius r).  A silhouette with a concave neck or handle root therefore scores higher than its
convex hull, whose best grasp can only use flat or convex parts.

Force closure
-------------
Two frictional point contacts with friction coefficient mu are in force closure when the
segment joining them lies strictly inside both friction cones (Nguyen 1988): with outward unit
normals n_1, n_2 and u the unit vector from contact 1 to contact 2,
``-u . n_1 > cos(atan mu)`` and ``u . n_2 > cos(atan mu)``.  With mu = 0 no pair passes.
Optionally (``check_access``) each finger must also reach its contact along the closing line
from outside without crossing the contour elsewhere.
"""

import functools
from dataclasses import dataclass, field, fields, replace

import numpy as np

from av_drake.perception import efd
from av_drake.perception.efd_grasp_params import EfdGraspParams, GraspStatus
from av_drake.perception.silhouette import has_enough_points, outer_contour, touches_border

__all__ = [
    "EfdGraspParams",
    "Grasp",
    "GraspStatus",
    "force_closure",
    "invalid_grasp",
    "graded_invalid",
    "metres_to_pixels",
    "synthesize_grasp",
    "contact_candidates",
    "best_grasp",
]


def _frozen(a, shape) -> np.ndarray:
    """Return a read-only float copy of ``a`` with the given shape."""
    arr = np.array(a, dtype=float).reshape(shape)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Grasp:
    """A two-finger grasp in the image.

    Attributes
    ----------
    points : (2, 2) float ndarray
        Contact points, rows ``(u, v)`` in pixels (+u right, +v down).
    direction : (2,) float ndarray
        Unit closing direction in the image, from ``points[0]`` towards ``points[1]``;
        (0, 0) for an invalid grasp.
    quality : float
        ``-(kappa_1 + kappa_2)`` (see the module docstring); ``invalid_quality`` if invalid.
    valid : bool
        True when a force-closure grasp was found.
    t : (2,) float ndarray
        EFD parameters of the two contacts in [0, 1).
    curvatures : (2,) float ndarray
        Signed curvature (convex positive, same units as the quality) at the contacts.
    width_px : float
        Distance between the contacts (pixels).
    status : str
        One of :class:`GraspStatus`.
    terms : (3,) float ndarray
        The quality's terms before weighting: concavity ``-(kappa_1 + kappa_2)`` (uncapped),
        force-closure margin m and centroid offset e (see :class:`EfdGraspParams`).
    """

    points: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    direction: np.ndarray = field(default_factory=lambda: np.zeros(2))
    quality: float = -1.0
    valid: bool = False
    t: np.ndarray = field(default_factory=lambda: np.zeros(2))
    curvatures: np.ndarray = field(default_factory=lambda: np.zeros(2))
    width_px: float = 0.0
    status: str = GraspStatus.NOT_COMPUTED
    terms: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        object.__setattr__(self, "points", _frozen(self.points, (2, 2)))
        object.__setattr__(self, "terms", _frozen(self.terms, (3,)))
        object.__setattr__(self, "direction", _frozen(self.direction, (2,)))
        object.__setattr__(self, "t", _frozen(self.t, (2,)))
        object.__setattr__(self, "curvatures", _frozen(self.curvatures, (2,)))
        object.__setattr__(self, "quality", float(self.quality))
        object.__setattr__(self, "valid", bool(self.valid))
        object.__setattr__(self, "width_px", float(self.width_px))
        for name in ("points", "direction", "t", "curvatures", "quality", "width_px", "terms"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"Grasp.{name} must be finite, got {getattr(self, name)!r}")

    def __reduce__(self):
        # Copies (Drake clones abstract values with deepcopy) and pickles go through
        # __post_init__ again, so their arrays stay read-only.
        return (type(self), tuple(getattr(self, f.name) for f in fields(self)))

    def to_dict(self) -> dict:
        """JSON-ready dict (lists and Python scalars) of every field."""
        return {
            f.name: v.tolist() if isinstance(v, np.ndarray) else v
            for f in fields(self)
            for v in (getattr(self, f.name),)
        }


def invalid_grasp(status: str, invalid_quality: float = -1.0) -> Grasp:
    """An invalid grasp with the given status: zeros everywhere, quality ``invalid_quality``."""
    return Grasp(quality=invalid_quality, valid=False, status=status)


def graded_invalid(status: str, params: "EfdGraspParams", violation: float = 1.0) -> Grasp:
    """An invalid grasp scored ``invalid_quality - infeasibility_weight * clip(violation, 0, 1)``
    (see :class:`EfdGraspParams`; a NaN or infinite violation counts as 1)."""
    v = float(violation)
    v = 1.0 if not np.isfinite(v) else min(max(v, 0.0), 1.0)
    return invalid_grasp(status, params.invalid_quality - params.infeasibility_weight * v)


def metres_to_pixels(width_m: float, depth_m: float, focal_px: float) -> float:
    """Image length (pixels) of a segment of ``width_m`` metres parallel to the image plane at
    ``depth_m`` metres, for a focal length of ``focal_px`` pixels (pinhole projection)."""
    for name, value in (("width_m", width_m), ("depth_m", depth_m), ("focal_px", focal_px)):
        if not (np.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return float(width_m * focal_px / depth_m)


def force_closure(p1, n1, p2, n2, mu: float) -> np.ndarray:
    """Antipodal force-closure test for two frictional point contacts (planar).

    Parameters
    ----------
    p1, p2 : (2,) or (M, 2) array_like, contact points.
    n1, n2 : (2,) or (M, 2) array_like, **outward** unit normals at the contacts.
    mu : float, friction coefficient >= 0.

    Returns
    -------
    closure : bool ndarray of shape () or (M,)
        True where the line between the contacts lies strictly inside both friction cones.
        Coincident contacts are never in closure.
    """
    if not (np.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"mu must be finite and >= 0, got {mu!r}")
    arrays = [np.asarray(a, dtype=float) for a in (p1, n1, p2, n2)]
    for name, a in zip(("p1", "n1", "p2", "n2"), arrays):
        if a.shape[-1:] != (2,) or a.ndim > 2:
            raise ValueError(f"{name} must have shape (2,) or (M, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
    a1, b1, a2, b2 = arrays
    d = a2 - a1
    dist = np.linalg.norm(d, axis=-1)
    cos_cone = 1.0 / np.sqrt(1.0 + mu * mu)  # cos(atan(mu))
    with np.errstate(invalid="ignore", divide="ignore"):
        u = d / dist[..., None]
        in_cone_1 = np.sum(u * -b1, axis=-1) > cos_cone * np.linalg.norm(b1, axis=-1)
        in_cone_2 = np.sum(-u * -b2, axis=-1) > cos_cone * np.linalg.norm(b2, axis=-1)
    return np.asarray((dist > 0.0) & in_cone_1 & in_cone_2)


def contact_candidates(coeffs, locus, n_samples: int):
    """Sample the EFD contour for the grasp search.

    Returns
    -------
    t : (n,) parameters, points : (n, 2), normals : (n, 2) outward, kappa : (n,) convex-positive.
    """
    t = np.arange(n_samples, dtype=float) / n_samples
    return (
        t,
        efd.reconstruct(coeffs, locus, t),
        efd.normal(coeffs, t),
        efd.curvature(coeffs, t),
    )


def _rays_cross_polygon(origins, dirs, skip_index, polygon) -> np.ndarray:
    """For K rays, whether each crosses the closed polygon (n, 2) away from its own vertex.

    origins, dirs : (K, 2); skip_index : (K,) polygon vertex each ray starts at, whose two
    neighbouring segments on each side are ignored.  Returns (K,) bool.
    """
    n = polygon.shape[0]
    a = polygon
    e = np.roll(polygon, -1, axis=0) - polygon  # segment k: a_k + w e_k, w in [0, 1]
    # Solve o + s r = a + w e  (s > 0, 0 <= w <= 1) by 2-D cross products.
    r = dirs[:, None, :]
    q = a[None, :, :] - origins[:, None, :]
    denom = r[..., 0] * e[None, :, 1] - r[..., 1] * e[None, :, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (q[..., 0] * e[None, :, 1] - q[..., 1] * e[None, :, 0]) / denom
        w = (q[..., 0] * r[..., 1] - q[..., 1] * r[..., 0]) / denom
    k = np.arange(n)[None, :]
    gap = np.abs(k - skip_index[:, None])
    gap = np.minimum(gap, n - gap)
    near = gap <= 2
    hit = (np.abs(denom) > 1e-12) & (s > 1e-9) & (w >= 0.0) & (w <= 1.0) & ~near
    return hit.any(axis=1)


def best_grasp(coeffs, locus, params: EfdGraspParams | None = None, pair_filter=None) -> Grasp:
    """Exhaustive vectorised search over sampled contact pairs on an EFD contour.

    Parameters
    ----------
    coeffs : (order, 4) array_like, EFD coefficients (:func:`efd.efd_coefficients`).
    locus : (2,) array_like, their DC offset.
    params : EfdGraspParams, optional (``order`` is ignored: the coefficients set it).
    pair_filter : callable, optional
        ``pair_filter(points (n, 2), normals (n, 2), i (K,), j (K,)) -> (K,) bool``: which
        force-closure pairs ``(points[i], points[j])`` may be executed (e.g. the finger tips
        stay above the support plane); the rest are never chosen (status ``no_clearance`` if
        none is left).

    Returns
    -------
    Grasp
        The force-closure pair with the highest quality among the ``n_samples`` parameter
        samples (deterministic for equal qualities), or an invalid grasp with status
        ``no_force_closure`` (no pair passes) or ``no_accessible_grasp`` (every pair that
        passes is blocked for a finger, with ``check_access``).  Raises ValueError for a
        contour enclosing no area.
    """
    p = EfdGraspParams() if params is None else params
    t, pts, nrm, kappa = contact_candidates(coeffs, locus, p.n_samples)
    if p.normalize_curvature:
        kappa = kappa * np.sqrt(abs(efd.signed_area(coeffs)) / np.pi)

    ii, jj = _pair_indices(p.n_samples)
    d = pts[jj] - pts[ii]  # pair k joins contact ii[k] to contact jj[k] (ii < jj)
    dist = np.hypot(d[:, 0], d[:, 1])
    cos_cone = 1.0 / np.sqrt(1.0 + p.mu * p.mu)
    # Antipodal test (module docstring) without normalising d: compare with cos * dist.
    c1 = -(d[:, 0] * nrm[ii, 0] + d[:, 1] * nrm[ii, 1])
    c2 = d[:, 0] * nrm[jj, 0] + d[:, 1] * nrm[jj, 1]
    antipodal = (c1 > cos_cone * dist) & (c2 > cos_cone * dist) & (dist >= max(p.min_width_px, 1e-9))
    ok = antipodal if p.max_width_px is None else antipodal & (dist <= p.max_width_px)
    pairs = np.flatnonzero(ok)
    if pairs.size == 0:
        violation = 1.0
        if p.max_width_px is not None and antipodal.any():  # only too wide: how much
            violation = (float(dist[antipodal].min()) - p.max_width_px) / p.max_width_px
        return graded_invalid(GraspStatus.NO_FORCE_CLOSURE, p, violation)
    if pair_filter is not None:
        keep = np.asarray(pair_filter(pts, nrm, ii[pairs], jj[pairs]), bool)
        if keep.shape != pairs.shape:
            raise ValueError(f"pair_filter must return {pairs.shape} bools, got shape {keep.shape}")
        if not keep.any():
            violation = 1.0
            shortfall = getattr(pair_filter, "shortfall", None)
            if shortfall is not None and p.infeasibility_weight > 0.0:
                violation = float(np.min(shortfall(pts, nrm, ii[pairs], jj[pairs])))
            return graded_invalid(GraspStatus.NO_CLEARANCE, p, violation)
        pairs = pairs[keep]

    # Quality: the sum of concavities of the two stable grasp points (module docstring),
    # optionally capped, plus the force-closure margin, minus the centroid offset.
    concavity = -(kappa[ii[pairs]] + kappa[jj[pairs]])
    dist_p = dist[pairs]
    margin = (np.minimum(c1[pairs], c2[pairs]) / dist_p - cos_cone) / max(1.0 - cos_cone, 1e-12)
    radius = np.sqrt(abs(efd.signed_area(coeffs)) / np.pi)
    rel = np.asarray(locus, float)[None, :] - pts[ii[pairs]]
    offset = np.abs(d[pairs, 0] * rel[:, 1] - d[pairs, 1] * rel[:, 0]) / dist_p / max(radius, 1e-12)
    capped = concavity if p.max_concavity is None else np.clip(concavity, -p.max_concavity, p.max_concavity)
    q = p.concavity_weight * capped + p.margin_weight * margin - p.offset_weight * offset
    chosen = -1
    for idx in _best_first(q, batch=64 if p.check_access else 1):
        if not p.check_access:
            chosen = int(idx[0])
            break
        k = pairs[idx]
        u = d[k] / dist[k, None]
        blocked = _rays_cross_polygon(pts[ii[k]], -u, ii[k], pts) | _rays_cross_polygon(
            pts[jj[k]], u, jj[k], pts
        )
        free = np.flatnonzero(~blocked)
        if free.size:
            chosen = int(idx[free[0]])
            break
    if chosen < 0:
        return graded_invalid(GraspStatus.NO_ACCESS, p, 0.0)

    k = pairs[chosen]
    i, j = int(ii[k]), int(jj[k])
    return Grasp(
        points=np.vstack([pts[i], pts[j]]),
        direction=d[k] / dist[k],
        quality=float(q[chosen]),
        valid=True,
        t=np.array([t[i], t[j]]),
        curvatures=np.array([kappa[i], kappa[j]]),
        width_px=float(dist[k]),
        status=GraspStatus.OK,
        terms=np.array([concavity[chosen], margin[chosen], offset[chosen]]),
    )


@functools.lru_cache(maxsize=8)
def _pair_indices(n: int):
    """Index arrays (i, j) of all pairs i < j of n samples (cached: same n every frame)."""
    ii, jj = np.triu_indices(n, k=1)
    ii.flags.writeable = False
    jj.flags.writeable = False
    return ii, jj


def _best_first(q: np.ndarray, batch: int):
    """Yield index batches of q in decreasing order (ties: lower index first).

    The first batch comes from a partial sort, since the best pair is usually accessible.
    """
    if q.size > batch:
        top = np.argpartition(-q, batch - 1)[:batch]
        top = top[np.lexsort((top, -q[top]))]
        yield top
        rest = np.setdiff1d(np.arange(q.size), top)
        rest = rest[np.argsort(-q[rest], kind="stable")]
        for start in range(0, rest.size, batch):
            yield rest[start : start + batch]
    else:
        yield np.argsort(-q, kind="stable")


def _is_mask(source: np.ndarray) -> bool:
    """A boolean 2-D array, or any 2-D array whose second dimension is not 2, is a mask."""
    return source.ndim == 2 and (source.dtype == bool or source.shape[1] != 2)


def synthesize_grasp(source, params: EfdGraspParams | None = None, pair_filter=None, **overrides) -> Grasp:
    """Best force-closure grasp on the EFD contour of a silhouette.

    Parameters
    ----------
    source : (H, W) mask or (N, 2) contour
        A boolean (or H x W with W != 2 numeric) mask, non-zero = object; or contour points
        ``(u, v)`` in traversal order (e.g. :func:`silhouette.outer_contour`).
    params : EfdGraspParams, optional
    pair_filter : callable, optional
        Passed to :func:`best_grasp` (which pairs may be executed).
    **overrides
        Fields of :class:`EfdGraspParams` to replace for this call (e.g. ``max_width_px``).

    Returns
    -------
    Grasp
        ``valid`` False (and ``quality = invalid_quality``, minus ``infeasibility_weight``
        when that is set) for an empty mask, a mask touching
        the border, a contour with too few points, a contour enclosing no area, or when no
        contact pair is in force closure; never raises for these.

    Raises
    ------
    ValueError
        Malformed input: not a 2-D array, a contour with non-finite values, bad parameters.
    """
    p = EfdGraspParams() if params is None else params
    if overrides:
        p = replace(p, **overrides)
    src = np.asarray(source)
    if src.ndim != 2:
        raise ValueError(f"source must be an (H, W) mask or an (N, 2) contour, got {src.shape}")
    if _is_mask(src):
        if not np.any(src):
            return graded_invalid(GraspStatus.EMPTY, p)
        if p.reject_border and touches_border(src, p.border_margin_px):
            return graded_invalid(GraspStatus.TOUCHES_BORDER, p)
        contour = outer_contour(src)
    else:
        contour = src.astype(float)
        if not np.all(np.isfinite(contour)):
            raise ValueError("contour must contain only finite coordinates")
    if not has_enough_points(contour, max(p.min_contour_points, 3)):
        return graded_invalid(GraspStatus.TOO_FEW_POINTS, p)
    coeffs, locus = efd.efd_coefficients(contour, p.order)
    try:
        efd.orientation(coeffs)
    except ValueError:
        return graded_invalid(GraspStatus.DEGENERATE, p)
    return best_grasp(coeffs, locus, p, pair_filter)
