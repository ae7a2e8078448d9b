"""Generate the built-in textured object library (seeded, deterministic).

Writes, for every object of the catalogue, ``<out>/<name>/<name>.obj`` (with
``vt`` texture coordinates and ``vn`` normals), ``<name>.mtl`` (``map_Kd``),
``<name>.png`` (the texture atlas) and ``<name>/faces.yaml`` (where each face
sits in the atlas and whether its artwork is unique or shared), then
``<out>/objects.yaml``, an object set that ``av_drake.station.objects`` loads.

Three kinds of object, all with the origin at the bottom centre, z up, metres:

- ``box``: a cuboid. Front (normal +x) and back (-x) carry the object's own
  "brand" artwork; the side +y carries the shared ``nutrition`` panel and the side
  -y the shared ``ingredients`` panel; the top is a plain brand colour and the
  bottom the shared plain ``cardboard``.
- ``cylinder``: a can or a jar (lathe profile, a jar has a wider lid).  The label
  wraps around: an arc centred on +x holds the object's own artwork, the rest of
  the circle the shared ``barcode`` panel; lids and rims are plain.
- ``bottle``: a lathe profile of body, shoulder, neck and cap with a wrapped label
  made like the cylinder's (own arc centred on +x, shared ``barcode`` arc).

So the viewpoint matters the way it does for real products: only some directions
show distinctive, feature-rich artwork; the others show panels that several
objects share exactly (byte-identical pixels), or plain colour.

``faces.yaml`` (for tests and analysis; the object-set loader ignores it):
``regions`` maps each atlas region to ``rect_px: [x, y, w, h]`` (pixels, origin
top left), ``shared`` (panel id, or null when unique to the object) and
``plain``; ``faces`` lists, for a box, each face key with its outward ``normal``
in the object frame, and for a wrapped label the ``azimuth_turns`` range of its
own and shared arcs (0 = +x, towards +y).

Usage::

    python tools/make_objects.py --seed 0 --out models/objects --force
    python tools/make_objects.py --set grasp --out models/grasp_objects --force
    python tools/make_objects.py --set distinct --seed 1 --out DIR

(``--force`` replaces the set already in ``--out``; without it such a folder is refused.)

The second writes the grasping set: plain-coloured household objects (a box, a
spray bottle, a wine glass, beer and water bottles, a table tennis racket) with
realistic masses, in the same object-set format.  The third writes a set for learning by
manipulation (the second paper's Table 1): boxes, cans and bottles of random sizes whose every
face (box sides, top and bottom; a label's front and back arcs; the end discs of cans and
bottles and a bottle's shoulder) carries artwork of its own, so that no view is shared between
objects; textures at half the resolution.

The same seed gives byte-identical files.
"""

from __future__ import annotations

import argparse
import math
import shutil
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

KINDS = ("box", "cylinder", "bottle")

# Texels along the longest side of an object's own artwork region.
_ART_PX = 768
# Replicated border around each atlas region, so filtering never mixes regions.
_PAD = 4
_ATLAS_WIDTH = 1024
# Angular fraction of a wrapped label taken by the object's own artwork.
_OWN_ARC = 0.55
_SEGMENTS = 64
# Central fraction of the own arc seen at once from the front (about +-60 deg).
_WRAP_SAFE = (1.0 / 3.0) / _OWN_ARC

# Pixel sizes (w, h) of the shared panels; fixed so every object shares exact pixels.
_SHARED_SIZES = {
    "nutrition": (384, 768),
    "ingredients": (384, 768),
    "barcode": (512, 512),
}

# Built-in catalogue: (kind, name, dims, mass kg).  Box dims (width along y,
# depth along x, height); cylinder (radius, height, lid height or 0);
# bottle (radius, height, neck radius).
CATALOGUE = (
    ("box", "cereal_box", (0.19, 0.065, 0.25), 0.45),
    ("box", "cracker_box", (0.16, 0.06, 0.21), 0.35),
    ("box", "tea_box", (0.13, 0.075, 0.08), 0.12),
    ("box", "pasta_box", (0.10, 0.05, 0.22), 0.50),
    ("box", "rice_box", (0.12, 0.055, 0.17), 0.60),
    ("box", "match_box", (0.06, 0.05, 0.09), 0.05),
    ("cylinder", "soup_can", (0.034, 0.10, 0.0), 0.35),
    ("cylinder", "bean_can", (0.037, 0.12, 0.0), 0.42),
    ("cylinder", "coffee_tin", (0.05, 0.15, 0.0), 0.40),
    ("cylinder", "jam_jar", (0.035, 0.09, 0.015), 0.33),
    ("cylinder", "pickle_jar", (0.045, 0.16, 0.02), 0.75),
    ("bottle", "water_bottle", (0.033, 0.23, 0.013), 0.52),
    ("bottle", "sauce_bottle", (0.03, 0.19, 0.011), 0.40),
    ("bottle", "juice_bottle", (0.04, 0.24, 0.016), 0.95),
    ("bottle", "vinegar_bottle", (0.035, 0.25, 0.012), 0.60),
)

_LETTERS = "BCDFGHKLMNPRSTVZ"
_VOWELS = "AEIOUY"
_WORDS = (
    "SUGAR", "SALT", "WHEAT", "OATS", "MILK", "WATER", "MALT", "CORN", "RICE",
    "HONEY", "COCOA", "VITAMIN", "IRON", "FIBRE", "SOY", "YEAST", "OIL", "SPICE",
)


# ----------------------------------------------------------------------------
# Colour and drawing helpers
# ----------------------------------------------------------------------------


def _hsv(h: float, s: float, v: float) -> tuple:
    """BGR tuple (0-255 ints) of an HSV colour with h in turns, s and v in [0, 1]."""
    px = np.uint8([[[int(round((h % 1.0) * 180)) % 180, int(round(s * 255)), int(round(v * 255))]]])
    b, g, r = cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


@dataclass(frozen=True)
class _Palette:
    """Brand colours of one object."""

    main: tuple
    accent: tuple
    dark: tuple
    light: tuple
    plain: tuple


def _palette(hue: float, rng: np.random.Generator) -> _Palette:
    """A high-contrast scheme around ``hue`` (turns)."""
    shift = rng.choice([0.5, 0.33, 0.67])
    return _Palette(
        main=_hsv(hue, rng.uniform(0.7, 0.95), rng.uniform(0.75, 0.95)),
        accent=_hsv(hue + shift, rng.uniform(0.8, 1.0), rng.uniform(0.85, 1.0)),
        dark=_hsv(hue + rng.uniform(-0.05, 0.05), 0.9, rng.uniform(0.15, 0.3)),
        light=_hsv(hue, rng.uniform(0.05, 0.2), 0.98),
        plain=_hsv(hue, rng.uniform(0.5, 0.7), rng.uniform(0.5, 0.7)),
    )


def _word(rng: np.random.Generator, lo: int = 4, hi: int = 7) -> str:
    """A pronounceable made-up brand word."""
    n = int(rng.integers(lo, hi + 1))
    return "".join(
        (_LETTERS if i % 2 == 0 else _VOWELS)[int(rng.integers(0, len(_LETTERS if i % 2 == 0 else _VOWELS)))]
        for i in range(n)
    )


def _fit_text(img, text, center, max_w, max_h, color, outline, font):
    """Draw ``text`` as large as fits in max_w x max_h centred on ``center``.

    The glyphs are rendered once large, cropped to their ink and resized, so the
    fit is exact whatever font metrics OpenCV reports; ``outline`` (a colour or
    None) draws a dilated border behind them for contrast on any background.
    """
    (tw, th), base = cv2.getTextSize(text, font, 4.0, 8)
    canvas = np.zeros((3 * (th + base) + 20, tw + 2 * th + 20), np.uint8)
    cv2.putText(canvas, text, (th + 10, 2 * th + 10), font, 4.0, 255, 8, cv2.LINE_AA)
    ys, xs = np.nonzero(canvas)
    ink = canvas[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    border = max(2, int(0.07 * max_h)) if outline is not None else 0
    k = min((max_w - 2 * border) / ink.shape[1], (max_h - 2 * border) / ink.shape[0])
    w = max(1, int(ink.shape[1] * k))
    h = max(1, int(ink.shape[0] * k))
    mask = cv2.resize(ink, (w, h), interpolation=cv2.INTER_AREA)
    mask = cv2.copyMakeBorder(mask, border, border, border, border, cv2.BORDER_CONSTANT, value=0)
    x0 = int(round(center[0] - mask.shape[1] / 2))
    y0 = int(round(center[1] - mask.shape[0] / 2))
    # Clip the stamp to the image.
    ix0, iy0 = max(x0, 0), max(y0, 0)
    ix1 = min(x0 + mask.shape[1], img.shape[1])
    iy1 = min(y0 + mask.shape[0], img.shape[0])
    if ix1 <= ix0 or iy1 <= iy0:
        return
    layers = []
    if outline is not None:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * border + 1, 2 * border + 1))
        layers.append((cv2.dilate(mask, kernel), outline))
    layers.append((mask, color))
    roi = img[iy0:iy1, ix0:ix1].astype(np.float32)
    for m, col in layers:
        a = m[iy0 - y0:iy1 - y0, ix0 - x0:ix1 - x0].astype(np.float32)[..., None] / 255.0
        roi = roi * (1 - a) + np.asarray(col, np.float32) * a
    img[iy0:iy1, ix0:ix1] = np.round(roi).astype(np.uint8)


def _star(img, c, r_out, r_in, n, rot, color, edge):
    """Filled star polygon with an outline."""
    a = rot + np.arange(2 * n) * math.pi / n
    r = np.where(np.arange(2 * n) % 2 == 0, r_out, r_in)
    pts = np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], axis=1).astype(np.int32)
    cv2.fillPoly(img, [pts], color, cv2.LINE_AA)
    cv2.polylines(img, [pts], True, edge, max(2, int(r_out / 18)), cv2.LINE_AA)


def _logo(img, rng, c, r, pal: _Palette):
    """One of several bold logo shapes of radius ``r`` at ``c``."""
    style = int(rng.integers(0, 5))
    ci = (int(c[0]), int(c[1]))
    if style == 0:
        _star(img, c, r, r * rng.uniform(0.4, 0.6), int(rng.integers(5, 9)), rng.uniform(0, 1), pal.accent, pal.dark)
    elif style == 1:
        for k, col in enumerate([pal.dark, pal.accent, pal.light, pal.main, pal.dark]):
            cv2.circle(img, ci, int(r * (1 - 0.19 * k)), col, -1, cv2.LINE_AA)
    elif style == 2:
        cv2.circle(img, ci, int(r), pal.accent, -1, cv2.LINE_AA)
        n = int(rng.integers(8, 16))
        for k in range(n):
            a = 2 * math.pi * k / n + rng.uniform(0, 0.2)
            p = (int(c[0] + r * 0.95 * math.cos(a)), int(c[1] + r * 0.95 * math.sin(a)))
            cv2.line(img, ci, p, pal.dark, max(3, int(r / 10)), cv2.LINE_AA)
        cv2.circle(img, ci, int(r * 0.35), pal.light, -1, cv2.LINE_AA)
    elif style == 3:
        pts = np.array(
            [[c[0] - r, c[1] - r * 0.8], [c[0] + r, c[1] - r * 0.8], [c[0] + r * 0.8, c[1] + r * 0.2],
             [c[0], c[1] + r], [c[0] - r * 0.8, c[1] + r * 0.2]], np.int32)
        cv2.fillPoly(img, [pts], pal.dark, cv2.LINE_AA)
        inner = ((pts - np.array(c)) * 0.75 + np.array(c)).astype(np.int32)
        cv2.fillPoly(img, [inner], pal.accent, cv2.LINE_AA)
        _fit_text(img, _word(rng, 1, 2), c, r * 0.9, r * 0.8, pal.light, pal.dark, cv2.FONT_HERSHEY_TRIPLEX)
    else:
        for k in range(3):
            a = 2 * math.pi * k / 3 + rng.uniform(0, 1)
            p = (int(c[0] + 0.45 * r * math.cos(a)), int(c[1] + 0.45 * r * math.sin(a)))
            cv2.circle(img, p, int(r * 0.5), [pal.accent, pal.dark, pal.light][k], max(4, int(r / 7)), cv2.LINE_AA)


def _pattern_band(img, rng, y0, y1, pal: _Palette):
    """Fill rows y0..y1 with a bold pattern (stripes, checks, dots or zigzag)."""
    w = img.shape[1]
    h = y1 - y0
    style = int(rng.integers(0, 4))
    cv2.rectangle(img, (0, y0), (w, y1), pal.light, -1)
    step = int(rng.integers(24, 48))
    if style == 0:
        for x in range(-h, w + h, step):
            pts = np.array([[x, y1], [x + step // 2, y1], [x + step // 2 + h, y0], [x + h, y0]], np.int32)
            cv2.fillPoly(img, [pts], pal.main, cv2.LINE_AA)
    elif style == 1:
        for i, x in enumerate(range(0, w, step)):
            for j, y in enumerate(range(y0, y1, step)):
                if (i + j) % 2 == 0:
                    cv2.rectangle(img, (x, y), (x + step, min(y + step, y1)), pal.dark, -1)
    elif style == 2:
        for i, x in enumerate(range(step // 2, w, step)):
            for j, y in enumerate(range(y0 + step // 2, y1, step)):
                cv2.circle(img, (x, y), int(step * (0.2 + 0.2 * ((i + j) % 2))), pal.accent, -1, cv2.LINE_AA)
    else:
        xs = np.arange(0, w + step, step // 2)
        ys = np.where(np.arange(len(xs)) % 2 == 0, y0 + h * 0.25, y1 - h * 0.25)
        pts = np.stack([xs, ys], axis=1).astype(np.int32)
        cv2.polylines(img, [pts], False, pal.dark, max(4, h // 8), cv2.LINE_AA)


def _picture(img, rng, x0, y0, x1, y1, pal: _Palette):
    """A bold 'product picture': outlined blobs and polygons in the box x0..x1, y0..y1."""
    for _ in range(int(rng.integers(4, 8))):
        cx = rng.uniform(x0, x1)
        cy = rng.uniform(y0, y1)
        ax = rng.uniform(0.06, 0.16) * (x1 - x0)
        ay = rng.uniform(0.3, 0.6) * (y1 - y0)
        col = _hsv(rng.uniform(0, 1), rng.uniform(0.6, 1), rng.uniform(0.6, 1))
        if rng.uniform() < 0.6:
            cv2.ellipse(img, (int(cx), int(cy)), (int(ax), int(ay)), rng.uniform(0, 180), 0, 360, col, -1, cv2.LINE_AA)
            cv2.ellipse(img, (int(cx), int(cy)), (int(ax), int(ay)), 0, 0, 360, pal.dark, 3, cv2.LINE_AA)
        else:
            n = int(rng.integers(3, 7))
            a = np.sort(rng.uniform(0, 2 * math.pi, n))
            pts = np.stack([cx + ax * np.cos(a), cy + ay * np.sin(a)], axis=1).astype(np.int32)
            cv2.fillPoly(img, [pts], col, cv2.LINE_AA)
            cv2.polylines(img, [pts], True, pal.dark, 3, cv2.LINE_AA)


def brand_art(w: int, h: int, rng: np.random.Generator, pal: _Palette, brand: str,
              safe: float = 1.0) -> np.ndarray:
    """Unique, feature-rich artwork (h, w, 3) uint8 BGR of one product face.

    A two-tone background, a pattern band, a logo, a badge, the brand word in
    large outlined glyphs, a 'product picture' and a weight line, all placed and
    coloured from ``rng`` and ``pal``.  Logo, text and picture stay in the central
    ``safe`` fraction of the width (a wrapped label shows only its middle at once);
    background and band span the full width.
    """
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = pal.main
    # A diagonal two-tone split gives strong corners SIFT can hold on to.
    k = rng.uniform(0.35, 0.65)
    tilt = rng.uniform(-0.25, 0.25)
    pts = np.array([[0, int(h * (k + tilt))], [w, int(h * (k - tilt))], [w, h], [0, h]], np.int32)
    cv2.fillPoly(img, [pts], pal.light, cv2.LINE_AA)
    bh = int(h * rng.uniform(0.1, 0.15))
    if rng.uniform() < 0.5:
        _pattern_band(img, rng, 0, bh, pal)
        c0, c1 = bh, h
    else:
        _pattern_band(img, rng, h - bh, h, pal)
        c0, c1 = 0, h - bh
    ch = c1 - c0

    def at(f):
        return c0 + f * ch

    def ax(f):
        return w / 2 + (f - 0.5) * w * safe

    ws = w * safe

    left = rng.uniform() < 0.5
    logo_r = min(0.17 * ch, 0.24 * ws)
    _logo(img, rng, (ax(0.32 if left else 0.68), at(0.22)), logo_r, pal)
    badge_c = (int(ax(0.8 if left else 0.2)), int(at(0.2)))
    br = int(min(0.09 * ch, 0.13 * ws))
    cv2.circle(img, badge_c, br, pal.accent, -1, cv2.LINE_AA)
    cv2.circle(img, badge_c, br, pal.dark, max(3, br // 8), cv2.LINE_AA)
    _fit_text(img, f"{int(rng.integers(10, 99))}%", badge_c, br * 1.4, br * 0.8, pal.dark, None,
              cv2.FONT_HERSHEY_DUPLEX)
    fonts = (cv2.FONT_HERSHEY_TRIPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_SIMPLEX)
    font = fonts[int(rng.integers(0, len(fonts)))]
    _fit_text(img, brand, (w / 2, at(0.5)), ws * 0.92, ch * 0.2, pal.accent, pal.dark, font)
    _picture(img, rng, ax(0.12), at(0.66), ax(0.88), at(0.84), pal)
    sub = _word(rng, 3, 5) + " " + str(int(rng.integers(100, 999))) + "g"
    _fit_text(img, sub, (w / 2, at(0.93)), ws * 0.6, ch * 0.08, pal.dark, pal.light, cv2.FONT_HERSHEY_DUPLEX)
    return img


def _barcode(img, rng, x0, y0, x1, y1):
    """Black bars of random widths between x0..x1, y0..y1 on white."""
    cv2.rectangle(img, (x0, y0), (x1, y1), (255, 255, 255), -1)
    x = x0 + 8
    unit = max(2, (x1 - x0) // 90)
    while x < x1 - 8:
        bw = unit * int(rng.integers(1, 4))
        if rng.uniform() < 0.55:
            cv2.rectangle(img, (x, y0 + 6), (min(x + bw, x1 - 8), y1 - 6), (0, 0, 0), -1)
        x += bw


def shared_panel(panel: str, seed: int) -> np.ndarray:
    """Artwork (h, w, 3) uint8 BGR of a panel that several objects share exactly.

    Depends only on ``panel`` and ``seed``; ``panel`` is one of ``_SHARED_SIZES``.
    """
    if panel not in _SHARED_SIZES:
        raise ValueError(f"unknown shared panel {panel!r}; known: {', '.join(_SHARED_SIZES)}")
    w, h = _SHARED_SIZES[panel]
    rng = np.random.default_rng([seed, zlib.crc32(panel.encode())])
    img = np.full((h, w, 3), 255, np.uint8)
    black = (20, 20, 20)
    font = cv2.FONT_HERSHEY_DUPLEX
    if panel == "nutrition":
        cv2.rectangle(img, (10, 10), (w - 10, h - 10), black, 6)
        _fit_text(img, "Nutrition", (w / 2, 60), w * 0.85, 60, black, None, cv2.FONT_HERSHEY_TRIPLEX)
        _fit_text(img, "Facts", (w / 2, 125), w * 0.6, 55, black, None, cv2.FONT_HERSHEY_TRIPLEX)
        cv2.rectangle(img, (22, 165), (w - 22, 185), black, -1)
        y = 220
        while y < h - 130:
            word = _WORDS[int(rng.integers(0, len(_WORDS)))].title()
            cv2.putText(img, word, (30, y), font, 0.95, black, 2, cv2.LINE_AA)
            cv2.putText(img, f"{int(rng.integers(1, 60))}g", (w - 150, y), font, 0.95, black, 2, cv2.LINE_AA)
            cv2.putText(img, f"{int(rng.integers(1, 40))}%", (w - 80, y), font, 0.8, black, 2, cv2.LINE_AA)
            cv2.line(img, (22, y + 14), (w - 22, y + 14), black, 3 if rng.uniform() < 0.7 else 9)
            y += 44
        _barcode(img, rng, 40, h - 110, w - 40, h - 30)
    elif panel == "ingredients":
        img[:] = (200, 235, 245)
        _fit_text(img, "INGREDIENTS", (w / 2, 55), w * 0.88, 45, black, None, font)
        y = 110
        while y < h - 260:
            words = " ".join(_WORDS[int(rng.integers(0, len(_WORDS)))] for _ in range(2))
            cv2.putText(img, words, (24, y), cv2.FONT_HERSHEY_SIMPLEX, 0.9, black, 2, cv2.LINE_AA)
            y += 38
        # A recycling-style triangle of arrows.
        c = np.array([w / 2, h - 170.0])
        for k in range(3):
            a = -math.pi / 2 + 2 * math.pi * k / 3
            p = c + 70 * np.array([math.cos(a), math.sin(a)])
            q = c + 70 * np.array([math.cos(a + 2 * math.pi / 3), math.sin(a + 2 * math.pi / 3)])
            cv2.arrowedLine(img, tuple(int(v) for v in p), tuple(int(v) for v in q), (30, 120, 30), 12, cv2.LINE_AA, 0, 0.3)
        _fit_text(img, "BEST BEFORE 12 2027", (w / 2, h - 60), w * 0.85, 30, black, None, font)
    else:
        cv2.rectangle(img, (8, 8), (w - 8, h - 8), black, 5)
        _barcode(img, rng, 60, 40, w - 60, 250)
        digits = "".join(str(int(rng.integers(0, 10))) for _ in range(13))
        _fit_text(img, digits, (w / 2, 285), w * 0.75, 34, black, None, font)
        cv2.line(img, (30, 320), (w - 30, 320), black, 6)
        y = 360
        while y < h - 30:
            word = _WORDS[int(rng.integers(0, len(_WORDS)))]
            cv2.putText(img, word, (40, y), font, 1.0, black, 2, cv2.LINE_AA)
            cv2.putText(img, f"{int(rng.integers(1, 99))}mg", (w - 160, y), font, 1.0, black, 2, cv2.LINE_AA)
            y += 42
    return img


def _plain(color, size: int = 32) -> np.ndarray:
    """A featureless square of one colour."""
    img = np.zeros((size, size, 3), np.uint8)
    img[:] = color
    return img


# ----------------------------------------------------------------------------
# Atlas and mesh
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Region:
    """A named image placed in the atlas; ``shared`` is the panel id or '' if unique."""

    name: str
    image: np.ndarray
    shared: str = ""
    plain: bool = False


def _pack(regions: list) -> tuple:
    """First-fit shelf packing, tallest first.

    Returns (atlas (H, W, 3) uint8, {name: (x, y, w, h)} pixel rectangles).
    """
    rects = {}
    shelves = []  # [y, height, used width]
    order = sorted(range(len(regions)), key=lambda i: (-regions[i].image.shape[0], i))
    for i in order:
        h, w = regions[i].image.shape[:2]
        pw, ph = w + 2 * _PAD, h + 2 * _PAD
        if pw > _ATLAS_WIDTH:
            raise ValueError(f"region {regions[i].name!r} ({w} px) is wider than the atlas")
        shelf = next((s for s in shelves if s[2] + pw <= _ATLAS_WIDTH and ph <= s[1]), None)
        if shelf is None:
            shelf = [sum(s[1] for s in shelves), ph, 0]
            shelves.append(shelf)
        rects[regions[i].name] = (shelf[2] + _PAD, shelf[0] + _PAD, w, h)
        shelf[2] += pw
    height = sum(s[1] for s in shelves)
    atlas = np.zeros((height, _ATLAS_WIDTH, 3), np.uint8)
    for r in regions:
        rx, ry, w, h = rects[r.name]
        atlas[ry - _PAD:ry + h + _PAD, rx - _PAD:rx + w + _PAD] = cv2.copyMakeBorder(
            r.image, _PAD, _PAD, _PAD, _PAD, cv2.BORDER_REPLICATE)
    return atlas, rects


def _fmt(x: float) -> str:
    """Six-decimal text of ``x`` without a negative zero."""
    text = f"{x:.6f}"
    return "0.000000" if text == "-0.000000" else text


class _Mesh:
    """Accumulates OBJ vertices, texture coordinates, normals and triangles."""

    def __init__(self):
        self.v, self.vt, self.vn, self.f = [], [], [], []

    def vertex(self, p, uv, n) -> int:
        """Add one corner (position, uv, normal); return its 1-based index."""
        self.v.append(tuple(p))
        self.vt.append(tuple(uv))
        self.vn.append(tuple(n))
        return len(self.v)

    def tri(self, a, b, c):
        self.f.append((a, b, c))

    def obj_text(self, mtl_name: str, material: str) -> str:
        lines = [f"# generated by tools/make_objects.py", f"mtllib {mtl_name}", f"usemtl {material}"]
        lines += ["v " + " ".join(map(_fmt, p)) for p in self.v]
        lines += ["vt " + " ".join(map(_fmt, t)) for t in self.vt]
        lines += ["vn " + " ".join(map(_fmt, n)) for n in self.vn]
        lines += [f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in self.f]
        return "\n".join(lines) + "\n"


def _uv_of(rect, atlas_shape, s, t) -> tuple:
    """Atlas uv of the point (s, t) in [0, 1]^2 of a region (t = 1 is the image's top row)."""
    x, y, w, h = rect
    H, W = atlas_shape[:2]
    # Half-texel inset keeps the sample inside the region.
    u = (x + 0.5 + s * (w - 1)) / W
    v = 1.0 - (y + 0.5 + (1.0 - t) * (h - 1)) / H
    return u, v


def _box_mesh(mesh: _Mesh, dims, faces: dict, rects: dict, atlas_shape, offset=(0.0, 0.0, 0.0)):
    """Six textured faces of a box of (width y, depth x, height z), bottom centre at ``offset``.

    ``faces`` maps face key (+x, -x, +y, -y, +z, -z) to region name.  Each face is
    parameterised with u along ``z x n`` (image right as seen from outside, upright)
    and v along z (top and bottom: v along -x and +x).
    """
    wy, dx, hz = dims
    half = np.array([dx / 2, wy / 2, hz / 2])
    centre = np.asarray(offset, float) + np.array([0.0, 0.0, hz / 2])
    z = np.array([0.0, 0.0, 1.0])
    axes = {
        "+x": (np.array([1.0, 0, 0]), None), "-x": (np.array([-1.0, 0, 0]), None),
        "+y": (np.array([0, 1.0, 0]), None), "-y": (np.array([0, -1.0, 0]), None),
        "+z": (z, (np.array([0, 1.0, 0]), np.array([-1.0, 0, 0]))),
        "-z": (-z, (np.array([0, 1.0, 0]), np.array([1.0, 0, 0]))),
    }
    for key, (n, uvaxes) in axes.items():
        U, V = uvaxes if uvaxes is not None else (np.cross(z, n), z)
        c = centre + n * (np.abs(n) @ half)
        hu = np.abs(U) @ half
        hv = np.abs(V) @ half
        rect = rects[faces[key]]
        ids = [
            mesh.vertex(c + U * hu * su + V * hv * sv, _uv_of(rect, atlas_shape, (su + 1) / 2, (sv + 1) / 2), n)
            for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
        mesh.tri(ids[0], ids[1], ids[2])
        mesh.tri(ids[0], ids[2], ids[3])


def _lathe_mesh(mesh: _Mesh, segments: list, rects: dict, atlas_shape, offset=(0.0, 0.0)):
    """Surface of revolution about the vertical axis through ``offset`` (x, y).

    ``segments`` is a list of ``((r0, z0), (r1, z1), parts)``, following the profile
    from the bottom centre to the top centre; ``parts`` is a list of
    ``(a0, a1, region)`` angular ranges in turns (0 = +x, increasing towards +y), or
    ``(a0, a1, region, (v0, v1))`` to map the segment onto the rows ``v0..v1`` of the region
    (several wall segments sharing one artwork).  Wall segments map angle to u and height
    to v; flat discs map planar into their region.  Normals are per segment (smooth around z).
    """
    for (r0, z0), (r1, z1), parts in segments:
        dr, dz = r1 - r0, z1 - z0
        ln = math.hypot(dr, dz)
        flat = abs(dz) < 1e-12
        rmax = max(r0, r1)
        for part in parts:
            a0, a1, region = part[:3]
            v0, v1 = part[3] if len(part) > 3 else (0.0, 1.0)
            rect = rects[region]
            n_seg = max(2, int(math.ceil(_SEGMENTS * (a1 - a0))))
            ring = []
            for k in range(n_seg + 1):
                s = k / n_seg
                th = 2 * math.pi * (a0 + s * (a1 - a0))
                ct, st = math.cos(th), math.sin(th)
                normal = (dz * ct / ln, dz * st / ln, -dr / ln)
                pair = []
                for r, zz, t in ((r0, z0, 0.0), (r1, z1, 1.0)):
                    if flat:
                        uv = _uv_of(rect, atlas_shape, 0.5 + 0.5 * r / rmax * ct, 0.5 + 0.5 * r / rmax * st)
                    else:
                        uv = _uv_of(rect, atlas_shape, s, v0 + t * (v1 - v0))
                    pair.append(mesh.vertex((offset[0] + r * ct, offset[1] + r * st, zz), uv, normal))
                ring.append(pair)
            for k in range(n_seg):
                a, d = ring[k]
                b, c = ring[k + 1]
                if r0 > 0:
                    mesh.tri(a, b, c)
                if r1 > 0:
                    mesh.tri(a, c, d)


def _label_parts(own: str, shared: str) -> list:
    """Angular parts of a wrapped label: own arc centred on +x, shared arc elsewhere."""
    return [(-_OWN_ARC / 2, _OWN_ARC / 2, own), (_OWN_ARC / 2, 1 - _OWN_ARC / 2, shared)]


def _art_size(width_m: float, height_m: float, art_px: int = _ART_PX) -> tuple:
    """Pixel size (w, h) of an own-art region of the given physical size."""
    s = art_px / max(width_m, height_m)
    return max(64, int(round(width_m * s))), max(64, int(round(height_m * s)))


def _cylinder_profile(radius, height, lid, label_parts, plain, lid_region, top_region=None, bottom_region=None):
    """Segments of a can (lid == 0: rims) or a jar (lid > 0: wider lid on top).  ``top_region``,
    ``bottom_region``: artwork of the end discs (default: the lid's / the plain colour)."""
    rim = 0.006
    if lid > 0:
        rl = radius * 1.04
        body_top = height - lid
        return [
            ((0.0, 0.0), (radius, 0.0), [(0, 1, bottom_region or plain)]),
            ((radius, 0.0), (radius, 0.1 * body_top), [(0, 1, plain)]),
            ((radius, 0.1 * body_top), (radius, 0.9 * body_top), label_parts),
            ((radius, 0.9 * body_top), (radius, body_top), [(0, 1, plain)]),
            ((radius, body_top), (rl, body_top), [(0, 1, lid_region)]),
            ((rl, body_top), (rl, height), [(0, 1, lid_region)]),
            ((rl, height), (0.0, height), [(0, 1, top_region or lid_region)]),
        ]
    return [
        ((0.0, 0.0), (radius * 0.94, 0.0), [(0, 1, bottom_region or lid_region)]),
        ((radius * 0.94, 0.0), (radius, rim), [(0, 1, lid_region)]),
        ((radius, rim), (radius, height - rim), label_parts),
        ((radius, height - rim), (radius * 0.94, height), [(0, 1, lid_region)]),
        ((radius * 0.94, height), (0.0, height), [(0, 1, top_region or lid_region)]),
    ]


def _bottle_profile(radius, height, neck, label_parts, plain, cap_region, top_region=None, bottom_region=None,
                    shoulder_region=None):
    """Segments of a bottle: base, body (label), shoulder, neck, cap.  ``top_region`` (the cap's
    top), ``bottom_region`` (the base) and ``shoulder_region`` (one artwork over the shoulder's
    segments) default to the cap's / the plain colour."""
    body_top = 0.63 * height
    shoulder_top = 0.8 * height
    cap_bottom = 0.9 * height
    cap_r = neck * 1.25
    segs = [
        ((0.0, 0.0), (radius * 0.85, 0.0), [(0, 1, bottom_region or plain)]),
        ((radius * 0.85, 0.0), (radius, 0.015), [(0, 1, plain)]),
        ((radius, 0.015), (radius, 0.08 * height), [(0, 1, plain)]),
        ((radius, 0.08 * height), (radius, body_top), label_parts),
    ]
    n = 8
    prev = (radius, body_top)
    for k in range(1, n + 1):
        s = k / n
        # Cosine shoulder: tangent to the body below and to the neck above.
        r = neck + (radius - neck) * 0.5 * (1 + math.cos(math.pi * s))
        p = (r, body_top + s * (shoulder_top - body_top))
        segs.append((prev, p, [(0, 1, shoulder_region, ((k - 1) / n, k / n))] if shoulder_region
                     else [(0, 1, plain)]))
        prev = p
    segs += [
        (prev, (neck, cap_bottom), [(0, 1, plain)]),
        ((neck, cap_bottom), (cap_r, cap_bottom), [(0, 1, cap_region)]),
        ((cap_r, cap_bottom), (cap_r, height), [(0, 1, cap_region)]),
        ((cap_r, height), (0.0, height), [(0, 1, top_region or cap_region)]),
    ]
    return segs


def _write_model(out_dir: Path, name: str, mesh: _Mesh, atlas: np.ndarray) -> Path:
    """Write ``out_dir/name/name.{obj,mtl,png}``; return the folder."""
    folder = out_dir / name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.obj").write_text(mesh.obj_text(f"{name}.mtl", name))
    (folder / f"{name}.mtl").write_text(
        f"newmtl {name}\nKa 1 1 1\nKd 1 1 1\nKs 0.05 0.05 0.05\nNs 10\nd 1\nillum 2\nmap_Kd {name}.png\n")
    ok, png = cv2.imencode(".png", atlas, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError(f"PNG encoding failed for {name}")
    (folder / f"{name}.png").write_bytes(png.tobytes())
    return folder


def _default_dims(kind: str, rng: np.random.Generator) -> tuple:
    """Realistic random dimensions of a ``kind`` object (see CATALOGUE for the meaning)."""
    if kind == "box":
        return (rng.uniform(0.06, 0.19), rng.uniform(0.04, 0.07), rng.uniform(0.08, 0.25))
    if kind == "cylinder":
        return (rng.uniform(0.03, 0.05), rng.uniform(0.08, 0.16), 0.0)
    return (rng.uniform(0.028, 0.04), rng.uniform(0.18, 0.25), rng.uniform(0.011, 0.015))


def make_object(kind: str, name: str, seed: int, out_dir, *, dims=None, hue=None, distinct: bool = False,
                art_px: int = _ART_PX) -> dict:
    """Write ``out_dir/<name>/`` (OBJ, MTL, PNG atlas, faces.yaml) for one object.

    Parameters
    ----------
    kind : {"box", "cylinder", "bottle"}
    name : str
        Object name, also the folder and file stem.
    seed : int
        Library seed; the object's artwork depends on (seed, name), the shared
        panels on seed only, so objects of one seed share them exactly.
    out_dir : path
        Library folder.
    dims : tuple of 3 floats, optional
        Box (width y, depth x, height); cylinder (radius, height, lid height or 0);
        bottle (radius, height, neck radius).  Random realistic values if omitted.
    hue : float, optional
        Brand hue in turns; random if omitted.
    distinct : bool
        Every face its own artwork (no shared panel, no plain side): box sides, top and
        bottom carry artwork of their own, a wrapped label a front and a back artwork, a
        cylinder's or bottle's end discs (and a bottle's shoulder) artwork of their own
        (their faces listed with a ``normal``, as a box's).
    art_px : int
        Texels along the longest side of an artwork region.

    Returns
    -------
    dict
        ``{"name", "kind", "mesh"}`` with ``mesh`` relative to ``out_dir``.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown object kind {kind!r}; known: {', '.join(KINDS)}")
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    if dims is None:
        dims = _default_dims(kind, rng)
    dims = tuple(float(d) for d in dims)
    if len(dims) != 3 or not all(math.isfinite(d) and d >= 0 for d in dims) or min(dims[:2]) <= 0:
        raise ValueError(f"object {name!r}: bad dims {dims!r}")
    if hue is None:
        hue = float(rng.uniform())
    pal = _palette(hue, rng)
    brand = _word(rng)
    regions = []
    face_info = []
    if kind == "box" and distinct:
        wy, dx, hz = dims
        sizes = {"front": (wy, hz), "back": (wy, hz), "side_left": (dx, hz), "side_right": (dx, hz),
                 "top": (wy, dx), "bottom": (wy, dx)}
        for region, (a, b) in sizes.items():
            regions.append(_Region(region, brand_art(*_art_size(a, b, art_px), rng, pal,
                                                     brand if region == "front" else _word(rng))))
        faces = {"+x": "front", "-x": "back", "+y": "side_left", "-y": "side_right", "+z": "top", "-z": "bottom"}
        normals = {"+x": [1, 0, 0], "-x": [-1, 0, 0], "+y": [0, 1, 0], "-y": [0, -1, 0], "+z": [0, 0, 1], "-z": [0, 0, -1]}
        for key, region in faces.items():
            face_info.append({"face": key, "region": region, "normal": normals[key]})
    elif kind == "box":
        wy, dx, hz = dims
        fw, fh = _art_size(wy, hz)
        regions += [
            _Region("front", brand_art(fw, fh, rng, pal, brand)),
            _Region("back", brand_art(fw, fh, rng, pal, _word(rng))),
            _Region("nutrition", shared_panel("nutrition", seed), shared="nutrition"),
            _Region("ingredients", shared_panel("ingredients", seed), shared="ingredients"),
            _Region("top", _plain(pal.plain), plain=True),
            _Region("cardboard", _plain((150, 180, 200)), shared="cardboard", plain=True),
        ]
        faces = {"+x": "front", "-x": "back", "+y": "nutrition", "-y": "ingredients", "+z": "top", "-z": "cardboard"}
        normals = {"+x": [1, 0, 0], "-x": [-1, 0, 0], "+y": [0, 1, 0], "-y": [0, -1, 0], "+z": [0, 0, 1], "-z": [0, 0, -1]}
        for key, region in faces.items():
            face_info.append({"face": key, "region": region, "normal": normals[key]})
    else:
        radius, height = dims[0], dims[1]
        if kind == "cylinder":
            label_h = 0.8 * (height - dims[2]) if dims[2] > 0 else height - 0.012
        else:
            label_h = 0.55 * height
        own_arc = 0.5 if distinct else _OWN_ARC
        fw, fh = _art_size(own_arc * 2 * math.pi * radius, label_h, art_px if distinct else _ART_PX)
        # Cans have bare metal ends; jar lids and bottle caps take the brand accent.
        lid = _hsv(0.0, 0.0, 0.75) if kind == "cylinder" and dims[2] == 0 else pal.accent
        safe = (1.0 / 3.0) / own_arc
        regions += [
            _Region("front", brand_art(fw, fh, rng, pal, brand, safe=safe)),
            _Region("back", brand_art(fw, fh, rng, pal, _word(rng), safe=safe)) if distinct
            else _Region("barcode", shared_panel("barcode", seed), shared="barcode"),
            _Region("plain", _plain(pal.light if kind == "bottle" else pal.plain), plain=True),
            _Region("lid", _plain(lid), plain=True),
        ]
        other = "back" if distinct else "barcode"
        parts = [(-own_arc / 2, own_arc / 2, "front"), (own_arc / 2, 1 - own_arc / 2, other)]
        ends = {}
        if distinct:  # the end discs (and a bottle's shoulder) carry artwork of their own too
            top_r = radius * 1.04 if kind == "cylinder" and dims[2] > 0 else (
                radius if kind == "cylinder" else dims[2] * 1.25)
            for region, (a, b) in (("top", (2 * top_r, 2 * top_r)), ("bottom", (2 * radius, 2 * radius))):
                regions.append(_Region(region, brand_art(*_art_size(a, b, art_px), rng, pal, _word(rng))))
            ends = {"top_region": "top", "bottom_region": "bottom"}
            face_normals = {"top": [0, 0, 1], "bottom": [0, 0, -1]}
            if kind == "bottle":
                sh = (2 * math.pi * radius, 0.27 * height)
                regions.append(_Region("shoulder", brand_art(*_art_size(*sh, art_px), rng, pal, _word(rng))))
                ends["shoulder_region"] = "shoulder"
                face_normals["shoulder"] = [0, 0, 1]
        if kind == "cylinder":
            segs = _cylinder_profile(radius, height, dims[2], parts, "plain", "lid", **ends)
        else:
            segs = _bottle_profile(radius, height, dims[2], parts, "plain", "lid", **ends)
        face_info.append({"face": "label_own_arc", "region": "front", "azimuth_turns": [-own_arc / 2, own_arc / 2]})
        face_info.append({"face": "label_back_arc" if distinct else "label_shared_arc", "region": other,
                          "azimuth_turns": [own_arc / 2, 1 - own_arc / 2]})
        if distinct:
            for region, normal in face_normals.items():
                face_info.append({"face": region, "region": region, "normal": normal})
    atlas, rects = _pack(regions)
    mesh = _Mesh()
    if kind == "box":
        _box_mesh(mesh, dims, faces, rects, atlas.shape)
    else:
        _lathe_mesh(mesh, segs, rects, atlas.shape)

    folder = _write_model(Path(out_dir), name, mesh, atlas)
    manifest = {
        "name": name,
        "kind": kind,
        "dims": [round(d, 6) for d in dims],
        "texture": f"{name}.png",
        "brand": brand,
        "regions": {
            r.name: {"rect_px": [int(v) for v in rects[r.name]], "shared": r.shared or None, "plain": r.plain}
            for r in regions
        },
        "faces": face_info,
    }
    (folder / "faces.yaml").write_text(yaml.safe_dump(manifest, sort_keys=False))
    return {"name": name, "kind": kind, "mesh": f"{name}/{name}.obj"}


# ----------------------------------------------------------------------------
# Grasping set: household objects in plain colours
# ----------------------------------------------------------------------------


def _profile_segments(points, regions) -> list:
    """Lathe segments from profile ``points`` [(r, z), ...] with one region per segment."""
    if len(regions) != len(points) - 1:
        raise ValueError(f"{len(points)} profile points need {len(points) - 1} regions, got {len(regions)}")
    return [(points[i], points[i + 1], [(0, 1, regions[i])]) for i in range(len(points) - 1)]


def _shoulder(r0, z0, r1, z1, n=8) -> list:
    """Profile points (excluding the first) of a cosine blend from (r0, z0) to (r1, z1)."""
    return [
        (r1 + (r0 - r1) * 0.5 * (1 + math.cos(math.pi * k / n)), z0 + (z1 - z0) * k / n)
        for k in range(1, n + 1)
    ]


def _bottle_points(radius, height, neck, cap_r, body_top, shoulder_top, cap_bottom) -> list:
    """Profile of a plain bottle (base bevel, body, shoulder, neck, cap)."""
    pts = [(0.0, 0.0), (radius * 0.9, 0.0), (radius, 0.008), (radius, body_top)]
    pts += _shoulder(radius, body_top, neck, shoulder_top)
    pts += [(neck, cap_bottom), (cap_r, cap_bottom), (cap_r, height), (0.0, height)]
    return pts


def _grasp_box():
    colours = {"card": (70, 120, 170)}
    faces = {k: "card" for k in ("+x", "-x", "+y", "-y", "+z", "-z")}
    return colours, [("box", (0.10, 0.06, 0.14), faces, (0.0, 0.0, 0.0))]


def _spray_bottle():
    colours = {"body": (235, 225, 215), "head": (20, 120, 240)}
    pts = [(0.0, 0.0), (0.032, 0.0), (0.035, 0.005), (0.035, 0.15)]
    pts += _shoulder(0.035, 0.15, 0.013, 0.18)
    pts += [(0.013, 0.19), (0.016, 0.19), (0.016, 0.2), (0.0, 0.2)]
    regions = ["body"] * (len(pts) - 4) + ["head"] * 3
    head = {k: "head" for k in ("+x", "-x", "+y", "-y", "+z", "-z")}
    return colours, [
        ("lathe", _profile_segments(pts, regions), (0.0, 0.0)),
        ("box", (0.03, 0.07, 0.045), head, (0.015, 0.0, 0.2)),
        ("box", (0.012, 0.01, 0.035), head, (0.043, 0.0, 0.16)),
    ]


def _wine_glass():
    colours = {"glass": (225, 215, 200)}
    pts = [(0.0, 0.0), (0.035, 0.0), (0.035, 0.004), (0.006, 0.006), (0.004, 0.012), (0.004, 0.085)]
    pts += _shoulder(0.004, 0.085, 0.042, 0.14, n=10)
    pts += _shoulder(0.042, 0.14, 0.036, 0.2, n=6)
    pts += [(0.0, 0.2)]
    return colours, [("lathe", _profile_segments(pts, ["glass"] * (len(pts) - 1)), (0.0, 0.0))]


def _beer_bottle():
    colours = {"glass": (20, 60, 110), "cap": (40, 180, 220)}
    pts = _bottle_points(0.031, 0.235, 0.0115, 0.0135, 0.13, 0.175, 0.225)
    regions = ["glass"] * (len(pts) - 4) + ["cap"] * 3
    return colours, [("lathe", _profile_segments(pts, regions), (0.0, 0.0))]


def _water_bottle():
    colours = {"plastic": (240, 215, 170), "cap": (170, 60, 20)}
    pts = _bottle_points(0.034, 0.215, 0.014, 0.016, 0.14, 0.18, 0.198)
    regions = ["plastic"] * (len(pts) - 4) + ["cap"] * 3
    return colours, [("lathe", _profile_segments(pts, regions), (0.0, 0.0))]


def _table_tennis_racket():
    colours = {"rubber": (40, 40, 200), "wood": (90, 150, 200)}
    blade_r, thick = 0.075, 0.007
    # Blade centre chosen so the bounds are centred on the origin (length 0.235 m).
    xb = 0.0425
    blade = [(0.0, 0.0), (blade_r, 0.0), (blade_r, thick), (0.0, thick)]
    handle = {k: "wood" for k in ("+x", "-x", "+y", "-y", "+z", "-z")}
    return colours, [
        ("lathe", _profile_segments(blade, ["rubber"] * 3), (xb, 0.0)),
        ("box", (0.028, 0.095, 0.024), handle, (xb - blade_r - 0.0375, 0.0, 0.0)),
    ]


# (name, kind, mass kg, builder): builders return ({region: BGR}, parts).
GRASP_CATALOGUE = (
    ("box", "box", 0.25, _grasp_box),
    ("spray_bottle", "spray_bottle", 0.45, _spray_bottle),
    ("wine_glass", "glass", 0.16, _wine_glass),
    ("beer_bottle", "bottle", 0.55, _beer_bottle),
    ("water_bottle", "bottle", 0.52, _water_bottle),
    ("table_tennis_racket", "racket", 0.085, _table_tennis_racket),
)


def make_grasp_object(name: str, out_dir) -> dict:
    """Write ``out_dir/<name>/`` (OBJ, MTL, PNG of colour swatches) for a grasping object.

    ``name`` is one of ``GRASP_CATALOGUE``; returns ``{"name", "kind", "mesh", "mass"}``.
    """
    row = next((r for r in GRASP_CATALOGUE if r[0] == name), None)
    if row is None:
        raise ValueError(f"unknown grasp object {name!r}; known: {', '.join(r[0] for r in GRASP_CATALOGUE)}")
    _, kind, mass, builder = row
    colours, parts = builder()
    atlas, rects = _pack([_Region(k, _plain(c, 16), plain=True) for k, c in colours.items()])
    mesh = _Mesh()
    for part in parts:
        if part[0] == "box":
            _box_mesh(mesh, part[1], part[2], rects, atlas.shape, offset=part[3])
        else:
            _lathe_mesh(mesh, part[1], rects, atlas.shape, offset=part[2])
    _write_model(Path(out_dir), name, mesh, atlas)
    return {"name": name, "mesh": f"{name}/{name}.obj", "mass": mass, "kind": kind}


def _make_distinct_set(out: Path, seed: int, count: int) -> int:
    """``count`` objects (boxes, cans, bottles in turn, random sizes) with every face distinctive."""
    if count < 2:
        raise SystemExit(f"--count must be >= 2, got {count}")
    rng = np.random.default_rng([seed, 99])
    hues = (np.arange(count) + rng.uniform(0, 1)) / count
    hues = hues[rng.permutation(count)]
    entries = []
    for i in range(count):
        kind = KINDS[i % len(KINDS)]
        name = f"{_word(rng).lower()}_{kind}"
        while any(e["name"] == name for e in entries):
            name = f"{_word(rng).lower()}_{kind}"
        entry = make_object(kind, name, seed, out, hue=float(hues[i]), distinct=True, art_px=_ART_PX // 2)
        entries.append({"name": name, "mesh": entry["mesh"], "mass": 0.3, "kind": kind})
    out.mkdir(parents=True, exist_ok=True)
    header = (f"# Distinct object set (every face its own artwork), generated by tools/make_objects.py "
              f"--set distinct --seed {seed} --count {count}")
    (out / "objects.yaml").write_text(header + "; do not edit by hand.\n"
                                      + yaml.safe_dump({"objects": entries}, sort_keys=False))
    return 0


def _clear_old_set(parser, out: Path, force: bool) -> None:
    """Refuse an ``out`` that holds an object set unless ``force``; with it, remove the folders
    of the objects that set lists (so none of them is left beside the new set's)."""
    old = out / "objects.yaml"
    if not old.is_file():
        return
    if not force:
        parser.error(f"{out} already holds an object set ({old}): pass --force to replace it, or choose "
                     "another --out")
    try:
        listed = (yaml.safe_load(old.read_text()) or {}).get("objects") or []
        folders = {Path(str(entry["mesh"])).parts[0] for entry in listed}
    except (yaml.YAMLError, AttributeError, KeyError, TypeError, IndexError) as e:
        parser.error(f"--force: cannot read the object set to replace, {old} ({e}); remove it by hand")
    for folder in sorted(folders):
        path = out / folder
        if folder not in ("", ".", "..") and path.is_dir() and path.resolve().parent == out.resolve():
            shutil.rmtree(path)
    old.unlink()


def main(argv=None) -> int:
    """Write the built-in catalogue (``--set textured``) or the grasping set to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", choices=("textured", "grasp", "distinct"), default="textured",
                        help="textured recognition library (default), plain grasping objects, or a library "
                             "whose objects differ from every side (no shared panels; random shapes from --seed)")
    parser.add_argument("--count", type=int, default=12, help="objects of the distinct set (default 12)")
    parser.add_argument("--seed", type=int, default=0,
                        help="library seed (default 0): textured set: the hues, artwork and shared panels; "
                             "distinct set: the names, sizes, hues and artwork; the grasp set ignores it")
    parser.add_argument("--out", type=Path, required=True,
                        help="output folder (the built-in sets: models/objects, models/grasp_objects)")
    parser.add_argument("--only", nargs="*", default=None, help="generate only these catalogue names")
    parser.add_argument("--force", action="store_true",
                        help="replace the object set already in --out (its objects' folders are removed first)")
    args = parser.parse_args(argv)
    if args.set != "distinct" and args.count != parser.get_default("count"):
        parser.error(f"--count sets the size of the distinct set only; the {args.set} set is its whole catalogue "
                     "(--only NAME ... picks some of it)")
    if args.set == "distinct" and args.count < 2:  # before --force removes anything
        parser.error(f"--count must be >= 2, got {args.count}")
    if args.set == "distinct" and args.only is not None:
        parser.error("--only picks from the textured or grasp catalogue; the distinct set's names are drawn "
                     "from --seed (--count sets how many)")
    names = [c[1] for c in CATALOGUE] if args.set == "textured" else [c[0] for c in GRASP_CATALOGUE]
    if args.only is not None:
        missing = sorted(set(args.only) - set(names))
        if missing:
            parser.error(f"unknown catalogue names: {', '.join(missing)} (the {args.set} catalogue: "
                         f"{', '.join(names)})")
    out = args.out
    _clear_old_set(parser, out, args.force)
    if args.set == "distinct":
        return _make_distinct_set(out, args.seed, args.count)
    entries = []
    if args.set == "textured":
        # Evenly spaced, shuffled hues keep every brand's colour scheme distinct.
        rng = np.random.default_rng(args.seed)
        hues = (np.arange(len(CATALOGUE)) + rng.uniform(0, 1)) / len(CATALOGUE)
        hues = hues[rng.permutation(len(CATALOGUE))]
        for i, (kind, name, dims, mass) in enumerate(CATALOGUE):
            if args.only is None or name in args.only:
                entry = make_object(kind, name, args.seed, out, dims=dims, hue=float(hues[i]))
                entries.append({"name": name, "mesh": entry["mesh"], "mass": mass, "kind": kind})
        kind_of_set = "Built-in object set" if args.seed == 0 and args.only is None else "Object set"
        header = f"# {kind_of_set}, generated by tools/make_objects.py --seed {args.seed}"
    else:
        for name in names:
            if args.only is None or name in args.only:
                entries.append(make_grasp_object(name, out))
        header = "# Grasping object set, generated by tools/make_objects.py --set grasp"
    if args.only is not None:  # the header is the command that makes the set again
        header += " --only " + " ".join(args.only)
    out.mkdir(parents=True, exist_ok=True)
    text = header + "; do not edit by hand.\n" + yaml.safe_dump({"objects": entries}, sort_keys=False)
    (out / "objects.yaml").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
