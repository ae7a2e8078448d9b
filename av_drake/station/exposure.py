"""Camera auto exposure: a bank of exposures and the ``AutoExposure`` LeafSystem.

Not in the paper (its webcam's own auto exposure is not described). RenderEngineVtk's
lights are fixed when the engine is made, so an exposure is a render engine: the scene's
lights scaled by ``2 ** stop`` (:func:`~av_drake.station.lighting.lighting_parameters`'s
``exposure``; the renderer shades linearly and clips to 8 bits afterwards, so that is a
camera's exposure before the sensor saturates, not a gain on the clipped image). The bank has
one engine per stop in ``EXPOSURE_STOPS`` (named by :func:`renderer_name`) and one colour
camera on each; ``AutoExposure`` passes on the image of one of them.

Metering is the textbook centre-weighted average: the mean luma (ITU-R BT.601 weights) of
the central ``METER_FRACTION`` of the image's width and height, aimed at middle grey
(``MIDDLE_GREY``: 18% reflectance, 118 of 255 in sRGB). Because the image clips, a mean
read at one exposure does not predict the mean at another, so the camera compares: at each
update, when the current image is more than ``PROBE_STOPS`` off middle grey, it also renders
the neighbouring exposure in the direction of middle grey and moves there if that image is
closer to middle grey by more than ``HYSTERESIS_STOPS``, or if it meters the same (the centre
saturated or black at both); one stop per update, as a camera's auto exposure settles over frames. A scene well exposed at stop 0 stays at stop 0, so the
nominal light's images are the fixed-exposure camera's; the numbers are the photographic
conventions above, not fitted to a scene.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from av_drake._checks import check_period

#: Exposures of the bank, in stops (exposure ``2 ** stop``; 0 is the scene's own light).
EXPOSURE_STOPS = (-2, -1, 0, 1, 2)
#: The metering target: middle grey (18% reflectance) in 8-bit sRGB.
MIDDLE_GREY = 118.0
#: The metered region: this central fraction of the image's width and of its height.
METER_FRACTION = 0.5
#: An image within this many stops of middle grey is not compared with a neighbour.
PROBE_STOPS = 0.25
#: A neighbour must be closer to middle grey by more than this (stops) to be taken.
HYSTERESIS_STOPS = 0.1

_LUMA = np.array([0.299, 0.587, 0.114])


def renderer_name(stop: int) -> str:
    """The render engine of exposure ``2 ** stop``: ``"vtk"`` for stop 0 (the scene's one
    engine without auto exposure), else e.g. ``"vtk_ev-1"``."""
    return "vtk" if int(stop) == 0 else f"vtk_ev{int(stop):+d}"


def metered_luma(image, fraction: float = METER_FRACTION) -> float:
    """Mean luma (0-255) of the central ``fraction`` of an (H, W, 3|4) uint8 image."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] < 3 or a.shape[0] < 2 or a.shape[1] < 2:
        raise ValueError(f"metering needs an (H, W, 3|4) image, got shape {a.shape}")
    h, w = a.shape[:2]
    dh, dw = max(1, int(round(h * fraction / 2))), max(1, int(round(w * fraction / 2)))
    centre = a[h // 2 - dh:h // 2 + dh, w // 2 - dw:w // 2 + dw, :3].astype(float)
    return float((centre @ _LUMA).mean())


def stops_from_middle_grey(luma: float) -> float:
    """``log2(MIDDLE_GREY / luma)``: the exposure change (stops) that would bring a linear
    image's metered luma to middle grey (a black image counts as luma 0.5)."""
    return float(np.log2(MIDDLE_GREY / max(float(luma), 0.5)))


def exposure_step(index: int, image_at, n: int) -> int:
    """The next bank index of the auto exposure from ``index`` (module notes).

    ``image_at(i)`` returns the image at bank index ``i`` (rendered only when asked);
    indices run over ``0 .. n - 1`` in increasing exposure.
    """
    error = stops_from_middle_grey(metered_luma(image_at(index)))
    if abs(error) <= PROBE_STOPS:
        return index
    neighbour = index + (1 if error > 0 else -1)
    if not 0 <= neighbour < n:
        return index
    neighbour_error = stops_from_middle_grey(metered_luma(image_at(neighbour)))
    # A neighbour that meters the same (the centre saturated or black at both) says nothing:
    # follow the direction, as a camera steps out of saturation.
    same = abs(neighbour_error - error) < 1e-9
    return neighbour if same or abs(neighbour_error) < abs(error) - HYSTERESIS_STOPS else index


def settled_index(index: int, image_at, n: int) -> int:
    """:func:`exposure_step` from ``index`` until it stops moving (at most ``n`` steps)."""
    for _ in range(n):
        step = exposure_step(index, image_at, n)
        if step == index:
            break
        index = step
    return index


class AutoExposure(LeafSystem):
    """Passes on the colour image of one exposure of the bank, chosen by metering.

    .. pydrake_system::

        name: AutoExposure
        input_ports:
        - color_image_ev-2
        - ...
        - color_image_ev+2
        output_ports:
        - color_image
        - exposure

    One input per stop of ``stops`` (increasing), each the colour image of a camera on
    :func:`renderer_name`'s engine. The discrete state is the bank index, starting at stop 0
    and updated every ``period_sec`` by :func:`exposure_step`; ``color_image`` evaluates only
    the current index's input (so only that camera renders, plus a neighbour at an update
    that compares), and ``exposure`` is ``[2 ** stop]``. :meth:`settle` runs the update until
    it stops moving (a camera switched on before the run starts).
    """

    def __init__(self, *, period_sec: float, stops=EXPOSURE_STOPS, width: int = 0, height: int = 0):
        super().__init__()
        stops = tuple(int(s) for s in stops)
        if len(stops) < 1 or 0 not in stops or list(stops) != sorted(set(stops)):
            raise ValueError(f"exposure stops must be distinct, increasing and include 0, got {stops!r}")
        period_sec = check_period(period_sec)
        self.stops = stops
        model = Value(ImageRgba8U(width, height)) if width else Value(ImageRgba8U())
        self._inputs = [self.DeclareAbstractInputPort(f"color_image_ev{s:+d}", model) for s in stops]
        self._state = self.DeclareDiscreteState(np.array([float(stops.index(0))]))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period_sec, offset_sec=0.0, update=self._update)
        self.DeclareAbstractOutputPort("color_image", lambda: model.Clone(), self._calc_image,
                                       prerequisites_of_calc={self.all_sources_ticket()})
        self.DeclareVectorOutputPort("exposure", 1, self._calc_exposure,
                                     prerequisites_of_calc={self.xd_ticket()})

    def index(self, context) -> int:
        return int(context.get_discrete_state(self._state).get_value()[0])

    def _image(self, context, i):
        return self._inputs[i].Eval(context)

    def _next_index(self, context) -> int:
        return exposure_step(self.index(context), lambda i: self._image(context, i).data, len(self.stops))

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector([float(self._next_index(context))])

    def _calc_image(self, context, output):
        output.set_value(self._image(context, self.index(context)))

    def _calc_exposure(self, context, output):
        output.SetFromVector([2.0 ** self.stops[self.index(context)]])

    def settle(self, context) -> int:
        """Apply the update until the index stops moving (at most one pass over the bank);
        returns the settled stop."""
        index = settled_index(self.index(context), lambda i: self._image(context, i).data, len(self.stops))
        context.SetDiscreteState(self._state, np.array([float(index)]))
        return self.stops[index]
