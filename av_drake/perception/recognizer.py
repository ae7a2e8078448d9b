"""The ``Recognizer`` LeafSystem: camera image in, class probabilities and success value out.

A thin Drake wrapper around :class:`~av_drake.perception.bag_of_features.BagOfFeatures`.
All state (the low-pass filtered probabilities and the latest result) lives in the
Context's discrete state, updated periodically at the loop rate.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageGrey8U, ImageRgba8U

from av_drake.perception.bag_of_features import BagOfFeatures, RecognitionResult
from av_drake.perception.sift import depth_edge_filter
from av_drake.perception.threads import one_blas_thread
from av_drake._checks import check_period, is_real, plain_numbers


def check_class_margin(margin, name: str = "class_margin") -> float:
    """``margin`` as a float if it is in [0, 1), else a ValueError naming ``name``."""
    if not (is_real(margin) and np.isfinite(margin) and 0.0 <= margin < 1.0):
        raise ValueError(f"{name} must be in [0, 1), got {margin!r}")
    return float(margin)


def check_occlusion_edge_m(m, name: str = "occlusion_edge_m") -> float:
    """``m`` as a float if it is finite and >= 0 (metres), else a ValueError naming ``name``."""
    if not (is_real(m) and np.isfinite(m) and m >= 0):
        raise ValueError(f"{name} must be finite and >= 0, got {m!r}")
    return float(m)


def most_probable_class(filtered, previous: int | None, margin: float = 0.0) -> int:
    """The most probable class with hysteresis: ``previous`` unless another class's
    probability exceeds ``filtered[previous]`` by more than ``margin`` (then the arg-max).

    The paper low-pass filters the class probabilities "to avoid rapid switching of the
    most probable class" (Calli et al. 2018, Sec. III-B2); under occlusion two classes can
    stay within a few percent of each other for seconds and the arg-max of the filtered
    probabilities still flips every few frames, each flip restarting the optimizer.  A
    margin keeps the class until a rival is clearly ahead.  A class at the stop
    probability p >= 0.95 always becomes the best (the others sum to at most 0.05).
    """
    p = np.asarray(filtered, float)
    best = int(np.argmax(p))
    if previous is None or margin <= 0.0 or not (0 <= previous < p.size):
        return best
    return best if p[best] > p[previous] + margin else int(previous)


@dataclass(frozen=True)
class RecognizerParams:
    """Parameters of :class:`Recognizer`.

    Attributes
    ----------
    period_sec : float
        Period of the recognition update (the paper's loop rate, 7 Hz).
    time_constant : float
        Time constant (s) of the first-order low-pass filter on the probabilities, which
        keeps the best class from switching on single noisy frames; 0 disables filtering.
    width, height : int or None
        Camera image size used for the input port's model value; ``None`` leaves the
        model value empty (0 x 0) and any image size is accepted.
    class_margin : float
        Hysteresis of the most probable class (probability units, in [0, 1)): ``best_class``
        changes only when another class's filtered probability exceeds the current one's by
        more than this (:func:`most_probable_class`); 0 (the default) is the plain arg-max.
    occlusion_edge_m : float
        :class:`Recognizer` only (> 0 declares its ``depth_image`` and ``object_mask`` inputs):
        drop the SIFT keypoints whose neighbourhood spans at least this much depth (m) over the
        object mask's pixels, an edge between two foreground surfaces: one thing in front of
        another near the object, e.g. an occluder's rim (:func:`depth_edge_filter` with a mask;
        the object's outline against the background stays). 0 (the default): every keypoint.
    """

    period_sec: float = 1.0 / 7.0
    time_constant: float = 0.5
    width: int | None = None
    height: int | None = None
    class_margin: float = 0.0
    occlusion_edge_m: float = 0.0

    def __post_init__(self):
        plain_numbers(self)
        check_class_margin(self.class_margin)
        check_occlusion_edge_m(self.occlusion_edge_m)
        check_period(self.period_sec)
        if not (np.isfinite(self.time_constant) and self.time_constant >= 0.0):
            raise ValueError(f"time_constant must be >= 0, got {self.time_constant!r}")
        if (self.width is None) != (self.height is None):
            raise ValueError(
                f"give both width and height or neither, got width={self.width!r}, "
                f"height={self.height!r}"
            )
        if self.width is not None and not (self.width > 0 and self.height > 0):
            raise ValueError(f"image size must be positive, got {self.width!r}x{self.height!r}")

    @property
    def filter_gain(self) -> float:
        """Gain ``alpha = 1 - exp(-T / tau)`` of the discretised first-order filter."""
        if self.time_constant == 0.0:
            return 1.0
        return float(1.0 - np.exp(-self.period_sec / self.time_constant))


def filter_probabilities(
    filtered: np.ndarray, raw: np.ndarray, gain: float, initialised: bool
) -> np.ndarray:
    """One step of the probability low-pass filter.

    ``p_f <- p_f + alpha (p_raw - p_f)`` (the exact discretisation of
    ``tau dp_f/dt = p_raw - p_f`` with ``p_raw`` held over a period); the first step
    starts the filter at ``p_raw`` so it does not begin from an arbitrary prior.  A convex
    combination of distributions is a distribution, so the output still sums to 1.

    Parameters
    ----------
    filtered, raw : (K,) float
    gain : float in (0, 1]
    initialised : bool
        False before the first update.
    """
    if not initialised:
        return np.array(raw, float)
    return filtered + gain * (raw - filtered)


class RecognizerBase(LeafSystem):
    """What every recognizer system shares: the state layout, the filter and the outputs.

    A subclass declares its input ports, calls :meth:`_declare_outputs` with the result of
    an empty view, and implements :meth:`_recognize` (context -> RecognitionResult).  The
    discrete state is ``[filtered p (K), raw p (K), scores (K), best_class, f_g,
    num_features, initialised]``; the outputs copy its slices, so they depend only on the
    state (no direct feedthrough).  See :class:`Recognizer` for the ports' meaning.
    """

    _OUTPUTS = ("probabilities", "raw_probabilities", "scores", "best_class", "f_g", "num_features")

    def __init__(self, class_names, params: RecognizerParams | None = None, **overrides):
        super().__init__()
        self._params = dataclasses.replace(params or RecognizerParams(), **overrides)
        self.class_names = list(class_names)
        k = len(self.class_names)
        self._k = k
        self._slices = {
            "probabilities": slice(0, k),
            "raw_probabilities": slice(k, 2 * k),
            "scores": slice(2 * k, 3 * k),
            "best_class": slice(3 * k, 3 * k + 1),
            "f_g": slice(3 * k + 1, 3 * k + 2),
            "num_features": slice(3 * k + 2, 3 * k + 3),
        }
        self._initialised_index = 3 * k + 3

    @property
    def params(self) -> RecognizerParams:
        """The parameters the system was built with (read only: the ports depend on them)."""
        return self._params

    def _declare_outputs(self, empty: RecognitionResult):
        """Declare the state (starting at ``empty``), the periodic update and the outputs."""
        self._state_index = self.DeclareDiscreteState(self._state_vector(empty, empty.probabilities, False))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self.params.period_sec, offset_sec=0.0, update=self._update
        )
        for name, sl in self._slices.items():
            self.DeclareVectorOutputPort(
                name=name,
                size=sl.stop - sl.start,
                calc=self._make_output(sl),
                prerequisites_of_calc={self.xd_ticket()},
            )

    def _image_model(self, image_type):
        """The model value of an image input port of the configured size (or empty)."""
        if self.params.width is not None:
            return Value(image_type(self.params.width, self.params.height))
        return Value(image_type())

    def _check_size(self, name, image):
        """Reject an image whose size differs from the configured one, naming the port."""
        if self.params.width is not None and (image.width(), image.height()) != (
            self.params.width,
            self.params.height,
        ):
            raise ValueError(
                f"{name} is {image.width()}x{image.height()}, the {type(self).__name__} was built "
                f"for {self.params.width}x{self.params.height}"
            )

    def _recognize(self, context) -> RecognitionResult:
        raise NotImplementedError

    def _state_vector(self, result: RecognitionResult, filtered: np.ndarray, initialised: bool,
                      previous_best: int | None = None):
        """Pack a result and the filtered probabilities into the state vector."""
        best = most_probable_class(filtered, previous_best, self.params.class_margin)
        return np.concatenate([
            filtered,
            result.probabilities,
            result.scores,
            # f_g is NaN before the first image, which the NN-ESC and the objective skip.
            [best, float(result.scores[best]) if initialised else np.nan, result.num_features, float(initialised)],
        ])

    def _update(self, context, discrete_state):
        """Periodic update: recognise the current view and filter the probabilities."""
        with one_blas_thread():  # the same scores in any process (perception/threads.py)
            result = self._recognize(context)
        x = context.get_discrete_state(self._state_index).get_value()
        filtered = filter_probabilities(
            x[self._slices["probabilities"]],
            result.probabilities,
            self.params.filter_gain,
            bool(x[self._initialised_index]),
        )
        previous = int(x[self._slices["best_class"]][0]) if x[self._initialised_index] else None
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            self._state_vector(result, filtered, True, previous)
        )

    def _make_output(self, sl: slice):
        """Calc callback copying one slice of the state to an output."""

        def calc(context, output: BasicVector):
            output.SetFromVector(context.get_discrete_state(self._state_index).get_value()[sl])

        return calc


class Recognizer(RecognizerBase):
    """Recognises the object in the camera image at a fixed rate.

    .. pydrake_system::

        name: Recognizer
        input_ports:
        - color_image
        - depth_image (optional)
        - object_mask (optional)
        output_ports:
        - probabilities
        - raw_probabilities
        - scores
        - best_class
        - f_g
        - num_features

    - ``color_image``: ImageRgba8U (abstract).
    - ``depth_image``: ImageDepth32F (abstract) of the same camera, declared only for a model
      that drops keypoints on depth edges (``model.needs_depth``) or with ``occlusion_edge_m`` > 0.
    - ``object_mask``: ImageGrey8U (abstract), nonzero on the object region (e.g.
      :class:`~av_drake.perception.gabor_recognizer.DepthObjectRegion`), declared only with
      ``occlusion_edge_m`` > 0: keypoints on depth edges inside it are dropped.
    - ``probabilities`` (K): low-pass filtered class probabilities (sum 1).
    - ``raw_probabilities`` (K), ``scores`` (K): the latest unfiltered probabilities and
      hyperplane distances.
    - ``best_class`` (1): index of the arg-max of the filtered probabilities (with
      ``class_margin`` > 0: kept until a rival leads by that margin, :func:`most_probable_class`).
    - ``f_g`` (1): success value, the current image's signed hyperplane distance for
      ``best_class`` (the most probable class after filtering, so f_g does not jump when
      a single frame's arg-max flips).
    - ``num_features`` (1): local features found in the latest image.

    Outputs depend only on the state (no direct feedthrough), so the Recognizer can sit in
    a feedback loop; they lag the image by one period (the update at t_k reads the image at
    t_k, a system updated at t_k reads the state before it).  Before the first update the
    outputs are those of an image without features, except ``f_g``, which is NaN (no
    measurement: the NN-ESC and the objective skip it, so a search does not start from a
    made-up value); the first update starts the filter at the raw probabilities.  The
    recognition loop primes it with the first image before t = 0
    (``EvalUniquePeriodicDiscreteUpdate``, :func:`av_drake.recognition.run.simulate_recognition`).  No ``restart``
    port is needed: a new run starts from a fresh Context.

    Parameters
    ----------
    model : BagOfFeatures
        A trained model.
    params : RecognizerParams, optional
    **overrides
        Fields of :class:`RecognizerParams` replacing those of ``params``
        (``Recognizer(model, period_sec=0.1, time_constant=0.3)``).

    Attributes
    ----------
    class_names : list of K str
    """

    def __init__(self, model: BagOfFeatures, params: RecognizerParams | None = None, **overrides):
        if not isinstance(model, BagOfFeatures):
            raise ValueError(f"model must be a BagOfFeatures, got {type(model).__name__}")
        super().__init__(model.class_names, params, **overrides)
        self._model = model
        self._color_image = self.DeclareAbstractInputPort(name="color_image",
                                                          model_value=self._image_model(ImageRgba8U))
        self._depth_image = self._object_mask = None
        if model.needs_depth or self.params.occlusion_edge_m > 0:
            self._depth_image = self.DeclareAbstractInputPort(name="depth_image",
                                                              model_value=self._image_model(ImageDepth32F))
        if self.params.occlusion_edge_m > 0:
            self._object_mask = self.DeclareAbstractInputPort(name="object_mask",
                                                              model_value=self._image_model(ImageGrey8U))
        self._declare_outputs(model.result_from_histogram(np.zeros(model.params.vocabulary_size), num_features=0))

    def _recognize(self, context) -> RecognitionResult:
        image = self._color_image.Eval(context)
        self._check_size("color_image", image)
        depth = keep = None
        if self._depth_image is not None:
            depth = self._depth_image.Eval(context)
            self._check_size("depth_image", depth)
            depth = depth.data[:, :, 0]
            if depth.shape != image.data.shape[:2]:
                raise ValueError(f"depth_image is {depth.shape[1]}x{depth.shape[0]}, color_image "
                                 f"{image.width()}x{image.height()}")
        if self._object_mask is not None:
            mask = self._object_mask.Eval(context)
            self._check_size("object_mask", mask)
            if mask.data.shape[:2] != depth.shape:
                raise ValueError(f"object_mask is {mask.width()}x{mask.height()}, depth_image "
                                 f"{depth.shape[1]}x{depth.shape[0]}")
            keep = depth_edge_filter(depth, self.params.occlusion_edge_m, mask=mask.data[:, :, 0] > 0)
        d = self._model.describe(image.data, keypoint_filter=keep, depth=depth)
        return self._model.result_from_histogram(self._model.histogram(d), num_features=d.shape[0])
