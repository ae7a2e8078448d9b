"""The lighting presets of the scenes: RenderEngineVtk lights by name.

``Scenario.lighting`` names one of ``LIGHTING_PRESETS`` (scenario.py): the nominal light,
the recognition protocol's dim and extreme side light, two training-only variants (low,
grazing) and the object-learning scene's second lab light (overhead).

``exposure`` scales every light of a preset: for the renderer's linear shading, clipped to
8 bits afterwards, that is a camera's exposure (a study knob, e.g. ``tools/
recognition_landscape.py --exposure``; the scenes use 1).
"""

import math

from pydrake.geometry import LightParameter, Rgba

from av_drake._checks import is_real


def lighting_parameters(preset: str, exposure: float = 1.0) -> list:
    """The RenderEngineVtk lights of a lighting preset (``LIGHTING_PRESETS``), scaled by ``exposure``."""
    if not (is_real(exposure) and math.isfinite(exposure) and exposure > 0):
        raise ValueError(f"exposure must be finite and > 0, got {exposure!r}")
    lights = _preset_lights(preset)
    for light in lights:
        light.intensity = light.intensity * float(exposure)
    return lights


def _preset_lights(preset: str) -> list:
    if preset == "nominal":
        return [
            LightParameter(type="directional", frame="camera", intensity=0.8,
                           direction=[0.0, 0.0, 1.0], color=Rgba(1, 1, 1)),
            LightParameter(type="directional", frame="world", intensity=0.4,
                           direction=[0.3, 0.2, -1.0], color=Rgba(1, 1, 1)),
        ]
    if preset == "dim":
        return [LightParameter(type="directional", frame="camera", intensity=0.15,
                               direction=[0.0, 0.0, 1.0], color=Rgba(1, 1, 1))]
    if preset == "side":
        # Extreme side light: one strong low light grazing from the side, no fill.
        # (``direction`` is where the light travels: it hits faces whose normal opposes it.)
        return [LightParameter(type="directional", frame="world", intensity=5.0,
                               direction=[0.6, 1.0, -0.3], color=Rgba(1, 0.97, 0.9))]
    # Two further presets for training views under varied light (not the protocol's test
    # lights): a darker camera light with a weak fill, and a strong grazing light from the
    # other side than "side".
    if preset == "low":
        return [
            LightParameter(type="directional", frame="camera", intensity=0.3,
                           direction=[0.0, 0.0, 1.0], color=Rgba(1, 1, 1)),
            LightParameter(type="directional", frame="world", intensity=0.1,
                           direction=[0.3, 0.2, -1.0], color=Rgba(1, 1, 1)),
        ]
    if preset == "grazing":
        return [LightParameter(type="directional", frame="world", intensity=3.0,
                               direction=[-0.8, -0.6, -0.4], color=Rgba(0.95, 0.97, 1))]
    if preset == "overhead":
        # A second lab lighting: warm ceiling light from above the robot, a weaker light at the camera.
        return [
            LightParameter(type="directional", frame="camera", intensity=0.45,
                           direction=[0.0, 0.0, 1.0], color=Rgba(1, 1, 1)),
            LightParameter(type="directional", frame="world", intensity=0.8,
                           direction=[-0.4, -0.3, -1.0], color=Rgba(1, 0.93, 0.82)),
        ]
    raise ValueError(f"unknown lighting preset {preset!r}; use one of nominal, dim, side, low, grazing, overhead")
