"""Gabor-jet SVM classifier (Ude et al. 2008, Sec. 4) and its ``Recognizer``-compatible LeafSystem.

:class:`GaborJetClassifier` classifies ellipse-normalised snapshots by their Gabor-jet
features (:mod:`~av_drake.perception.gabor_jets`) with nonlinear multiclass SVMs: one
RBF ``SVC`` per class against the rest (scikit-learn, seeded, on one precomputed Gram
matrix), scores in margin units and
probabilities exactly as the bag-of-features recognizer makes them (Platt sigmoids fitted
on a separate calibration set, softmax of their logits; ``fit_platt`` and
``platt_softmax`` are reused, see that module's notes).  So its
``f_g`` means the same for the active-recognition loop as the bag-of-features one.

Model files as for the bag-of-features model: ``model.json`` (format, version, parameters,
class names, metadata, SHA-256 of the arrays) + ``arrays.npz`` (``allow_pickle=False``);
a corrupt or foreign folder raises :class:`~av_drake.perception.model_files.ModelFormatError`.

:class:`GaborJetRecognizer` has the output ports of
:class:`~av_drake.perception.recognizer.Recognizer`; its object region comes from an
``object_mask`` input (the EM segmenter's, or :func:`object_region_from_depth`'s on a
camera that looks at a known viewsphere centre).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem
from pydrake.math import RigidTransform
from pydrake.systems.sensors import ImageDepth32F, ImageGrey8U, ImageRgba8U

from av_drake.perception.bag_of_features import RecognitionResult, platt_softmax
from av_drake.perception.bof_training import fit_platt
from av_drake.perception.gabor_jets import GaborJets, GaborParams
from av_drake.perception.model_files import ModelFormatError, read_model_files, write_model_files
from av_drake.perception.recognizer import RecognizerBase, RecognizerParams
from av_drake.perception.threads import one_blas_thread

FORMAT_NAME = "av_drake.gabor_jet_classifier"
FORMAT_VERSION = 1
_ARRAY_NAMES = ("support_vectors", "dual_coef", "intercept", "w_norm", "platt_a", "platt_b")


@dataclass(frozen=True)
class SvmParams:
    """SVM settings: ``C``, RBF ``gamma`` (None: ``1 / (D var(X))`` at training), class
    balancing of the one-vs-rest problems, the calibration share used when no separate
    calibration set is given, and the seed."""

    svm_c: float = 10.0
    svm_gamma: float | None = None
    balanced: bool = True
    calib_fraction: float = 0.25
    seed: int = 0

    def __post_init__(self):
        if not float(self.svm_c) > 0.0:
            raise ValueError(f"svm_c must be positive, got {self.svm_c!r}")
        if self.svm_gamma is not None and not float(self.svm_gamma) > 0.0:
            raise ValueError(f"svm_gamma must be positive or None, got {self.svm_gamma!r}")
        if not 0.0 < self.calib_fraction < 1.0:
            raise ValueError(f"calib_fraction must be in (0, 1), got {self.calib_fraction!r}")



def ellipse_from_mask(mask) -> tuple[np.ndarray, np.ndarray] | None:
    """Centre (2,) (column, row) and covariance (2, 2) of a mask's pixels; None if < 3 pixels."""
    m = np.asarray(mask) > 0
    if m.ndim != 2:
        raise ValueError(f"mask must be (H, W), got shape {m.shape}")
    mo = cv2.moments(m.astype(np.uint8), binaryImage=True)
    if mo["m00"] < 3:
        return None
    c = np.array([mo["m10"], mo["m01"]]) / mo["m00"]
    cov = np.array([[mo["mu20"], mo["mu11"]], [mo["mu11"], mo["mu02"]]]) / mo["m00"]
    cov = cov + np.eye(2) / 12.0  # a pixel's own extent keeps thin masks positive definite
    return c, cov


class GaborJetClassifier:
    """One-vs-rest RBF SVMs on Gabor-jet features with Platt/softmax probabilities.

    Build one with :meth:`fit` or :meth:`load`.  Arrays: ``support_vectors`` (M, D),
    ``dual_coef`` (M, K), ``intercept`` (K,), ``w_norm`` (K,), ``platt_a``/``platt_b`` (K,).
    """

    def __init__(self, *, gabor: GaborParams, svm: SvmParams, class_names: Sequence[str], gamma: float,
                 support_vectors, dual_coef, intercept, w_norm, platt_a, platt_b, metadata=None):
        names = [str(n) for n in class_names]
        k = len(names)
        if k < 2 or len(set(names)) != k:
            raise ValueError(f"class_names must be >= 2 distinct names, got {names!r}")
        self.gabor, self.svm, self.class_names = gabor, svm, names
        self.jets = GaborJets(gabor)
        d = self.jets.num_features
        self.support_vectors = np.asarray(support_vectors, np.float32)
        self.dual_coef = np.asarray(dual_coef, float)
        self.intercept, self.w_norm = np.asarray(intercept, float), np.asarray(w_norm, float)
        self.platt_a, self.platt_b = np.asarray(platt_a, float), np.asarray(platt_b, float)
        m = self.support_vectors.shape[0] if self.support_vectors.ndim == 2 else -1
        want = {"support_vectors": (m, d), "dual_coef": (m, k), "intercept": (k,), "w_norm": (k,),
                "platt_a": (k,), "platt_b": (k,)}
        for name, shape in want.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, expected {shape} "
                                 f"for {d} features and {k} classes")
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} holds non-finite values")
        if not float(gamma) > 0.0:
            raise ValueError(f"gamma must be positive, got {gamma!r}")
        self.gamma = float(gamma)
        self.metadata = dict(metadata or {})
        self._sv_sq = np.einsum("ij,ij->i", self.support_vectors, self.support_vectors).astype(float)

    @property
    def num_classes(self) -> int:
        return len(self.class_names)

    # ------------------------------------------------------------------ inference
    def decision_function(self, features) -> np.ndarray:
        """Scores (N, K) (or (K,)) in margin units of features (N, D) (or (D,))."""
        x = np.asarray(features, np.float32)
        single = x.ndim == 1
        x2 = np.atleast_2d(x)
        if x2.ndim != 2 or x2.shape[1] != self.jets.num_features:
            raise ValueError(f"features must be (N, {self.jets.num_features}), got shape {x.shape}")
        d2 = np.einsum("ij,ij->i", x2, x2)[:, None] + self._sv_sq[None, :] - 2.0 * (x2 @ self.support_vectors.T)
        f = np.exp(-self.gamma * np.maximum(d2, 0.0)) @ self.dual_coef + self.intercept
        return f[0] if single else f

    def probabilities(self, scores) -> np.ndarray:
        """Class probabilities from scores: the bag-of-features rule (softmax of Platt logits)."""
        return platt_softmax(scores, self.platt_a, self.platt_b)

    def result(self, features, num_features: int) -> RecognitionResult:
        """The :class:`RecognitionResult` of a feature vector (D,)."""
        s = self.decision_function(features)
        p = self.probabilities(s)
        best = int(np.argmax(p))
        return RecognitionResult(probabilities=p, scores=s, best_class=best, f_g=float(s[best]),
                                 num_features=int(num_features))

    def predict(self, image, center, covariance, mask=None) -> RecognitionResult:
        """Recognise the object whose enclosing ellipse is (center, covariance) in an image
        (``mask``: the object mask, see :func:`~av_drake.perception.gabor_jets.warp_snapshot`)."""
        with one_blas_thread():  # the same scores in any process (perception/threads.py)
            return self.result(self.jets.snapshot_features(image, center, covariance, mask), self.jets.num_points)

    def no_object_result(self) -> RecognitionResult:
        """The result of an empty object region (all-zero features, ``num_features`` 0)."""
        return self.result(np.zeros(self.jets.num_features, np.float32), 0)

    # ------------------------------------------------------------------ training
    @classmethod
    def fit(cls, features, labels, class_names, *, calib_features=None, calib_labels=None,
            gabor: GaborParams | None = None, svm: SvmParams | None = None, metadata=None):
        """Train the SVMs on (features (N, D), labels (N,)), the Platt sigmoids on a calibration set.

        Without ``calib_features`` a seeded, per-class share ``calib_fraction`` of the
        training samples is held out for calibration.
        """
        from sklearn.svm import SVC
        from threadpoolctl import threadpool_limits

        gabor, svm = gabor or GaborParams(), svm or SvmParams()
        names = [str(n) for n in class_names]
        k = len(names)
        x = np.asarray(features, np.float32)
        y = np.asarray(labels)
        if x.ndim != 2 or y.shape != (x.shape[0],):
            raise ValueError(f"features (N, D) and labels (N,) required, got {x.shape} and {y.shape}")
        if not np.issubdtype(y.dtype, np.integer) or y.min() < 0 or y.max() >= k:
            raise ValueError(f"labels must be ints in [0, {k}), got {np.unique(y)!r}")
        json.dumps(metadata or {})
        if calib_features is None:
            rng = np.random.default_rng(svm.seed)
            calib = np.zeros(len(y), bool)
            for c in range(k):
                idx = np.flatnonzero(y == c)
                n_cal = int(round(svm.calib_fraction * len(idx)))
                if len(idx) < 2 or n_cal < 1 or n_cal >= len(idx):
                    raise ValueError(f"class {names[c]!r} has {len(idx)} samples, too few to hold out calibration")
                calib[rng.choice(idx, n_cal, replace=False)] = True
            xc, yc, x, y = x[calib], y[calib], x[~calib], y[~calib]
        else:
            xc, yc = np.asarray(calib_features, np.float32), np.asarray(calib_labels)
            if xc.ndim != 2 or xc.shape[1] != x.shape[1] or yc.shape != (xc.shape[0],):
                raise ValueError(f"calibration set must be (N, {x.shape[1]}) with (N,) labels, "
                                 f"got {xc.shape}, {yc.shape}")
        for which, lab in (("training", y), ("calibration", yc)):
            missing = sorted(set(range(k)) - set(np.unique(lab).tolist()))
            if missing:
                raise ValueError(f"the {which} set has no sample of {[names[i] for i in missing]}")
        gamma = float(svm.svm_gamma) if svm.svm_gamma is not None else 1.0 / (x.shape[1] * max(float(x.var()), 1e-12))
        dual_full, intercept = np.zeros((len(y), k)), np.zeros(k)
        # One RBF Gram matrix serves all K one-vs-rest problems (the same optimisation as
        # kernel="rbf", without recomputing 16,000-dimensional distances K times).
        # One thread: the result then cannot depend on the machine's core count.
        with threadpool_limits(limits=1):
            sq = np.einsum("ij,ij->i", x, x).astype(float)
            gram_train = np.exp(-gamma * np.maximum(sq[:, None] + sq[None, :] - 2.0 * (x @ x.T), 0.0))
            for c in range(k):
                model = SVC(C=svm.svm_c, kernel="precomputed", random_state=svm.seed,
                            class_weight="balanced" if svm.balanced else None).fit(gram_train, (y == c).astype(int))
                dual_full[model.support_, c] = model.dual_coef_[0]
                intercept[c] = model.intercept_[0]
        used = np.flatnonzero(np.any(dual_full != 0.0, axis=1))
        sv, dual = x[used], dual_full[used]
        gram = gram_train[np.ix_(used, used)]
        w_norm = np.sqrt(np.maximum(np.einsum("ik,ij,jk->k", dual, gram, dual), 1e-24))
        unit = np.ones(k)
        out = cls(gabor=gabor, svm=svm, class_names=names, gamma=gamma, support_vectors=sv, dual_coef=dual,
                  intercept=intercept, w_norm=w_norm, platt_a=-unit, platt_b=0.0 * unit, metadata=metadata)
        scores = out.decision_function(xc)
        ab = [fit_platt(scores[:, c], yc == c) for c in range(k)]
        out.platt_a = np.array([a for a, _ in ab])
        out.platt_b = np.array([b for _, b in ab])
        return out

    # ------------------------------------------------------------------ persistence
    def save(self, directory) -> Path:
        """Write ``model.json`` + ``arrays.npz`` into ``directory``; return its path."""
        doc = {"gabor": dataclasses.asdict(self.gabor), "svm": dataclasses.asdict(self.svm),
               "class_names": self.class_names, "gamma": self.gamma,
               "num_features": self.jets.num_features, "metadata": self.metadata}
        return write_model_files(directory, format_name=FORMAT_NAME, format_version=FORMAT_VERSION, doc=doc,
                                 arrays={n: getattr(self, n) for n in _ARRAY_NAMES})

    @classmethod
    def load(cls, directory) -> "GaborJetClassifier":
        """Read a model written by :meth:`save`; :class:`ModelFormatError` if corrupt or foreign."""
        folder = Path(directory)
        doc, arrays = read_model_files(folder, format_name=FORMAT_NAME, format_version=FORMAT_VERSION,
                                       array_names=_ARRAY_NAMES, kind="Gabor-jet")
        try:
            # A model saved before ``mask_object`` existed was trained on unmasked windows.
            model = cls(gabor=GaborParams(**{"mask_object": False, **doc["gabor"]}), svm=SvmParams(**doc["svm"]),
                        class_names=doc["class_names"], gamma=doc["gamma"], metadata=doc.get("metadata", {}),
                        **arrays)
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFormatError(f"{folder} is corrupt or incompatible: {err}") from err
        if doc.get("num_features") != model.jets.num_features:
            raise ModelFormatError(f"{folder}: num_features={doc.get('num_features')!r}, the grid gives "
                                   f"{model.jets.num_features}")
        return model


def object_region_from_depth(depth, camera_info, X_WC, center_W, radius, min_z_W=None):
    """Pixels whose depth back-projects within ``radius`` of a known world point.

    On the UR5 the camera looks at the viewsphere centre, where the object stands.

    Parameters
    ----------
    depth : (H, W) float, metres (inf / nan / <= 0: no return)
    camera_info : pydrake CameraInfo (``focal_x``, ``focal_y``, ``center_x``, ``center_y``)
    X_WC : RigidTransform or (4, 4) pose of the camera in the world (Drake camera frame:
        x right, y down, z forward)
    center_W : (3,) world point, radius : float (m)
    min_z_W : float or None
        Points below this world height are left out (the support the object stands on,
        which a sphere around the object's centre also cuts).

    Returns
    -------
    mask : (H, W) bool
    ellipse : (center (2,), covariance (2, 2)) of the mask, or None if it has < 3 pixels
    """
    z = np.asarray(depth, float)
    if z.ndim == 3 and z.shape[2] == 1:
        z = z[..., 0]
    if z.ndim != 2 or z.shape != (camera_info.height(), camera_info.width()):
        raise ValueError(f"depth must be ({camera_info.height()}, {camera_info.width()}), got {z.shape}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive, got {radius!r}")
    T = np.asarray(X_WC.GetAsMatrix4() if hasattr(X_WC, "GetAsMatrix4") else X_WC, float)
    if T.shape != (4, 4):
        raise ValueError(f"X_WC must be a RigidTransform or (4, 4), got shape {T.shape}")
    v, u = np.mgrid[0:z.shape[0], 0:z.shape[1]]
    ok = np.isfinite(z) & (z > 0)
    zz = np.where(ok, z, 0.0)
    p_C = np.stack([(u - camera_info.center_x()) / camera_info.focal_x() * zz,
                    (v - camera_info.center_y()) / camera_info.focal_y() * zz, zz], axis=-1)
    p_W = p_C @ T[:3, :3].T + T[:3, 3]
    mask = ok & (np.linalg.norm(p_W - np.asarray(center_W, float), axis=-1) <= radius)
    if min_z_W is not None:
        mask &= p_W[..., 2] >= min_z_W
    return mask, ellipse_from_mask(mask)


class DepthObjectRegion(LeafSystem):
    """The object mask from a depth image and a known world point (:func:`object_region_from_depth`).

    .. pydrake_system::

        name: DepthObjectRegion
        input_ports:
        - depth_image
        - X_WC
        output_ports:
        - object_mask

    - ``depth_image``: ImageDepth32F (m); ``X_WC``: RigidTransform (abstract), the camera's pose.
    - ``object_mask``: ImageGrey8U, 255 where the depth lies within ``radius`` of ``center_W``
      (and above ``min_z_W``); feeds :class:`GaborJetRecognizer`'s ``object_mask``.

    Stateless (direct feedthrough).
    """

    def __init__(self, camera_info, center_W, radius: float, min_z_W: float | None = None):
        super().__init__()
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be positive, got {radius!r}")
        c = np.asarray(center_W, float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"center_W must be a finite 3-vector, got {center_W!r}")
        self._info, self._center, self._radius, self._min_z = camera_info, c, float(radius), min_z_W
        w, h = camera_info.width(), camera_info.height()
        self._depth = self.DeclareAbstractInputPort("depth_image", Value(ImageDepth32F(w, h)))
        self._pose = self.DeclareAbstractInputPort("X_WC", Value(RigidTransform()))
        self.DeclareAbstractOutputPort("object_mask", lambda: Value(ImageGrey8U(w, h)), self._calc)

    def _calc(self, context, output):
        mask, _ = object_region_from_depth(self._depth.Eval(context).data, self._info, self._pose.Eval(context),
                                           self._center, self._radius, self._min_z)
        image = ImageGrey8U(self._info.width(), self._info.height())
        image.mutable_data[..., 0] = mask.astype(np.uint8) * 255
        output.set_value(image)


class GaborJetRecognizer(RecognizerBase):
    """Recognises the object in its region of the camera image at a fixed rate.

    .. pydrake_system::

        name: GaborJetRecognizer
        input_ports:
        - color_image
        - object_mask
        output_ports:
        - probabilities
        - raw_probabilities
        - scores
        - best_class
        - f_g
        - num_features

    - ``color_image``: ImageRgba8U; ``object_mask``: ImageGrey8U, non-zero on the object
      (the EM segmenter's ``object_mask``); its pixels' mean and covariance give the
      enclosing ellipse of the warp.
    - The outputs are those of :class:`~av_drake.perception.recognizer.Recognizer` (same
      meaning, same low-pass filter, same :class:`RecognizerParams`); ``num_features`` is
      the number of jets (grid points), 0 when the mask is empty, and then the
      probabilities are the classifier's answer to all-zero features.
    """

    def __init__(self, model: GaborJetClassifier, params: RecognizerParams | None = None, **overrides):
        if not isinstance(model, GaborJetClassifier):
            raise ValueError(f"model must be a GaborJetClassifier, got {type(model).__name__}")
        super().__init__(model.class_names, params, **overrides)
        if self.params.occlusion_edge_m > 0:
            raise ValueError("occlusion_edge_m is the bag-of-features Recognizer's (SIFT keypoints); the "
                             "GaborJetRecognizer reads its jets inside the object mask only")
        self._model = model
        self._color = self.DeclareAbstractInputPort("color_image", self._image_model(ImageRgba8U))
        self._mask = self.DeclareAbstractInputPort("object_mask", self._image_model(ImageGrey8U))
        self._declare_outputs(model.no_object_result())

    def _recognize(self, context) -> RecognitionResult:
        color = self._color.Eval(context)
        self._check_size("color_image", color)
        image = color.data
        mask = self._mask.Eval(context).data[..., 0]
        if mask.shape != image.shape[:2]:
            raise ValueError(f"object_mask is {mask.shape[::-1]}, color_image {image.shape[1::-1]} (width, height)")
        ellipse = ellipse_from_mask(mask)
        return self._model.no_object_result() if ellipse is None else self._model.predict(image, *ellipse, mask)
