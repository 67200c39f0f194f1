"""Named colours: an sRGB palette with exact CIELAB values and a shading-aware namer.

The namer models an observed pixel as ``s · albedo`` in *linear* RGB (Lambertian shading
only scales the light an object reflects, ``s ≤ 1`` when the light is at most white), fits
the best shading factor ``s`` for every palette colour and compares the shaded palette
colour with the pixel in CIELAB (CIEDE2000). A small penalty on ``-ln s`` prefers "fully
lit" readings, which is what separates white from gray and orange from brown: each of those
pairs is, to first order, one colour under two light levels. Every masked pixel votes (deep
shadows and specular highlights excluded); the largest shares name the object.

Everything here is numpy; conversions follow IEC 61966-2-1 (sRGB) and CIE 1976 L*a*b*
with the D65 white point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Names are plain English words that a person would say; sRGB values are typical object
# colours (not the extreme CSS primaries). Of two names that are one colour under two light
# levels only one is kept (cyan not teal, blue not navy, red not maroon, yellow not olive).
# The simulator's palette (daaam_cli.sim.objects.PALETTE) uses a subset of these names.
PALETTE_SRGB: dict[str, tuple[int, int, int]] = {
    "red": (200, 35, 35),
    "orange": (240, 135, 20),
    "yellow": (235, 210, 40),
    "light green": (150, 210, 90),
    "green": (40, 150, 60),
    "cyan": (30, 175, 190),
    "light blue": (140, 190, 230),
    "blue": (40, 80, 200),
    "purple": (120, 50, 160),
    "magenta": (200, 40, 150),
    "pink": (240, 150, 180),
    "brown": (125, 75, 40),
    "beige": (225, 205, 165),
    "black": (25, 25, 25),
    "gray": (128, 128, 128),
    "white": (240, 240, 240),
}
"""Palette name → sRGB (0–255)."""

ALIASES: dict[str, str] = {
    "grey": "gray", "silver": "gray", "light gray": "gray", "dark gray": "gray",
    "teal": "cyan", "turquoise": "cyan", "aqua": "cyan",
    "violet": "purple", "lavender": "purple", "fuchsia": "magenta",
    "tan": "beige", "cream": "beige", "khaki": "beige",
    "navy": "blue", "dark blue": "blue", "sky blue": "light blue",
    "maroon": "red", "dark red": "red", "crimson": "red",
    "lime": "light green", "olive": "green", "dark green": "green",
    "gold": "yellow", "wood": "brown", "wooden": "brown",
}
"""Other names mapped onto the palette's (for comparing against another palette or ground truth)."""

_D65_WHITE = np.array([0.95047, 1.0, 1.08883])
_RGB_TO_XYZ = np.array([
    [0.4124564, 0.3575761, 0.1804375],
    [0.2126729, 0.7151522, 0.0721750],
    [0.0193339, 0.1191920, 0.9503041],
])
_LUMA = _RGB_TO_XYZ[1]


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] → linear RGB in [0, 1] (any shape ending in 3, or scalar)."""
    c = np.asarray(srgb, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear RGB in [0, 1] → sRGB in [0, 1]."""
    c = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def linear_to_lab(linear: np.ndarray) -> np.ndarray:
    """Linear RGB (..., 3) in [0, 1] → CIELAB (..., 3): L in [0, 100], a, b about ±128 (D65)."""
    xyz = np.asarray(linear, dtype=np.float64) @ _RGB_TO_XYZ.T / _D65_WHITE
    delta = 6.0 / 29.0
    f = np.where(xyz > delta**3, np.cbrt(xyz), xyz / (3 * delta**2) + 4.0 / 29.0)
    L = 116.0 * f[..., 1] - 16.0
    a = 500.0 * (f[..., 0] - f[..., 1])
    b = 200.0 * (f[..., 1] - f[..., 2])
    return np.stack([L, a, b], axis=-1)


_SRGB8_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0)


def srgb8_to_linear(rgb: np.ndarray) -> np.ndarray:
    """uint8 sRGB (..., 3) → linear RGB float64 in [0, 1] (table lookup)."""
    return _SRGB8_TO_LINEAR[np.asarray(rgb, dtype=np.uint8)]


def srgb8_to_lab(rgb: np.ndarray) -> np.ndarray:
    """uint8 sRGB (..., 3) → CIELAB (..., 3)."""
    return linear_to_lab(srgb_to_linear(np.asarray(rgb, dtype=np.float64) / 255.0))


@dataclass(frozen=True)
class Palette:
    """Named colours with their linear RGB and CIELAB values (arrays aligned with ``names``)."""

    names: tuple[str, ...]
    srgb8: np.ndarray
    linear: np.ndarray
    lab: np.ndarray

    @classmethod
    def from_srgb(cls, colours: dict[str, tuple[int, int, int]]) -> Palette:
        names = tuple(colours)
        srgb8 = np.array([colours[n] for n in names], dtype=np.float64)
        linear = srgb_to_linear(srgb8 / 255.0)
        return cls(names=names, srgb8=srgb8, linear=linear, lab=linear_to_lab(linear))


DEFAULT_PALETTE = Palette.from_srgb(PALETTE_SRGB)


def canonical_color_name(name: str) -> str:
    """Map a colour word (any case, aliases such as 'grey', 'cyan') onto this palette's name."""
    key = name.strip().lower().replace("_", " ").replace("-", " ")
    return ALIASES.get(key, key)


@dataclass(frozen=True)
class ColorNamerParams:
    """Tuning of :class:`ColorNamer` (defaults tuned on Lambertian-shaded renders of the palette)."""

    lightness_k: float = 1.5
    """CIEDE2000 lightness factor k_L: > 1 down-weights ΔL (shading changes lightness most)."""
    shade_penalty: float = 1.0
    """Distance added per unit of ``-ln s`` (prefers the fully lit reading of a pixel)."""
    min_shade: float = 0.15
    """Smallest shading factor (linear) considered; darker readings are clipped."""
    shadow_fraction: float = 0.12
    """Pixels darker than this fraction of the object's bright luminance are ignored (deep shadow)."""
    highlight_quantile: float = 0.99
    """Pixels above this luminance quantile are ignored (specular highlights, saturation)."""
    max_pixels: int = 4000
    """Subsample larger masks to about this many pixels (deterministic stride)."""


DEFAULT_NAMER = ColorNamerParams()


def delta_e_2000(lab1: np.ndarray, lab2: np.ndarray, k_l: float = 1.0) -> np.ndarray:
    """CIEDE2000 colour difference of broadcastable CIELAB arrays (..., 3) → (...).

    ``k_l`` > 1 down-weights lightness differences (the parametric factor of the standard).
    CIEDE2000 corrects CIELAB's hue non-uniformity in the blues, where plain ΔE*ab calls a
    saturated blue purple.
    """
    L1, a1, b1 = np.moveaxis(np.asarray(lab1, dtype=np.float64), -1, 0)
    L2, a2, b2 = np.moveaxis(np.asarray(lab2, dtype=np.float64), -1, 0)
    c_mean = 0.5 * (np.hypot(a1, b1) + np.hypot(a2, b2))
    g = 0.5 * (1.0 - np.sqrt(c_mean**7 / (c_mean**7 + 25.0**7)))
    a1p, a2p = (1.0 + g) * a1, (1.0 + g) * a2
    c1p, c2p = np.hypot(a1p, b1), np.hypot(a2p, b2)
    h1p = np.degrees(np.arctan2(b1, a1p)) % 360.0
    h2p = np.degrees(np.arctan2(b2, a2p)) % 360.0
    dl = L2 - L1
    dc = c2p - c1p
    dh = h2p - h1p
    dh = np.where(dh > 180.0, dh - 360.0, np.where(dh < -180.0, dh + 360.0, dh))
    dh = np.where(c1p * c2p == 0, 0.0, dh)
    dH = 2.0 * np.sqrt(c1p * c2p) * np.sin(np.radians(dh) / 2.0)
    l_mean = 0.5 * (L1 + L2)
    cp_mean = 0.5 * (c1p + c2p)
    hsum = h1p + h2p
    h_mean = np.where(np.abs(h1p - h2p) <= 180.0, hsum / 2.0,
                      np.where(hsum < 360.0, (hsum + 360.0) / 2.0, (hsum - 360.0) / 2.0))
    h_mean = np.where(c1p * c2p == 0, hsum, h_mean)
    t = (1.0 - 0.17 * np.cos(np.radians(h_mean - 30.0)) + 0.24 * np.cos(np.radians(2.0 * h_mean))
         + 0.32 * np.cos(np.radians(3.0 * h_mean + 6.0)) - 0.20 * np.cos(np.radians(4.0 * h_mean - 63.0)))
    d_theta = 30.0 * np.exp(-(((h_mean - 275.0) / 25.0) ** 2))
    r_c = 2.0 * np.sqrt(cp_mean**7 / (cp_mean**7 + 25.0**7))
    s_l = 1.0 + 0.015 * (l_mean - 50.0) ** 2 / np.sqrt(20.0 + (l_mean - 50.0) ** 2)
    s_c = 1.0 + 0.045 * cp_mean
    s_h = 1.0 + 0.015 * cp_mean * t
    r_t = -np.sin(np.radians(2.0 * d_theta)) * r_c
    tl, tc, th = dl / (k_l * s_l), dc / s_c, dH / s_h
    return np.sqrt(np.maximum(tl**2 + tc**2 + th**2 + r_t * tc * th, 0.0))


def _pixel_distances(linear: np.ndarray, palette: Palette, params: ColorNamerParams) -> np.ndarray:
    """(N, K) shading-aware distance of N linear-RGB pixels to the K palette colours."""
    c = palette.linear  # (K, 3)
    s = (linear @ c.T) / np.maximum((c * c).sum(axis=1), 1e-9)[None, :]  # (N, K) least-squares shade
    s = np.clip(s, params.min_shade, 1.0)
    shaded = s[:, :, None] * c[None, :, :]  # (N, K, 3)
    d = delta_e_2000(linear_to_lab(linear)[:, None, :], linear_to_lab(shaded), k_l=params.lightness_k)
    return d + params.shade_penalty * -np.log(s)


class ColorNamer:
    """Names pixel colours against a palette; caches the decision per 6-bit sRGB cell.

    The per-pixel decision (:func:`_pixel_distances`) depends only on the pixel's colour,
    so it is computed once per quantised colour (64³ cells, step 4 in 0–255) on first sight
    and looked up afterwards: a warm namer labels a 640×480 mask in a few milliseconds.
    """

    def __init__(self, palette: Palette = DEFAULT_PALETTE, params: ColorNamerParams = DEFAULT_NAMER) -> None:
        self.palette = palette
        self.params = params
        self._lut = np.full(64**3, -1, dtype=np.int16)

    def classify(self, rgb: np.ndarray) -> np.ndarray:
        """Palette index (N,) of each pixel of ``rgb`` ((N, 3) uint8 sRGB)."""
        q = np.asarray(rgb, dtype=np.uint8).reshape(-1, 3) >> 2
        cells = (q[:, 0].astype(np.int64) << 12) | (q[:, 1].astype(np.int64) << 6) | q[:, 2]
        labels = self._lut[cells]
        missing = labels < 0
        if missing.any():
            new = np.unique(cells[missing])
            centre = np.stack([new >> 12, (new >> 6) & 63, new & 63], axis=1).astype(np.float64) * 4.0 + 1.5
            linear = srgb_to_linear(centre / 255.0)
            self._lut[new] = np.argmin(_pixel_distances(linear, self.palette, self.params), axis=1)
            labels = self._lut[cells]
        return labels.astype(np.int64)

    def votes(self, rgb: np.ndarray) -> dict[str, float]:
        """Share of each palette colour among pixels ``rgb`` ((N, 3) uint8 sRGB).

        Deep shadows and the brightest ``1 - highlight_quantile`` are ignored. Returns
        name → share, largest first (shares sum to 1; colours without votes are absent).
        """
        params = self.params
        px = np.asarray(rgb).reshape(-1, 3)
        if len(px) == 0:
            return {}
        if len(px) > params.max_pixels:
            px = px[:: int(np.ceil(len(px) / params.max_pixels))]
        luma = srgb8_to_linear(px) @ _LUMA
        bright, hi = (float(v) for v in np.quantile(luma, [0.9, params.highlight_quantile]))
        keep = (luma >= params.shadow_fraction * bright) & (luma <= hi + 1e-12)
        if keep.sum() < max(8, 0.1 * len(px)):
            keep = np.ones(len(px), dtype=bool)
        best = self.classify(px[keep])
        totals = np.bincount(best, minlength=len(self.palette.names)).astype(np.float64)
        totals = totals / max(totals.sum(), 1e-12)
        order = np.argsort(-totals, kind="stable")
        return {self.palette.names[k]: float(totals[k]) for k in order if totals[k] > 0}

    def name_colors(self, rgb: np.ndarray, max_colors: int = 2, min_share: float = 0.3) -> list[tuple[str, float]]:
        """The dominant colour names of pixels ``rgb`` ((N, 3) uint8), with their shares.

        The first entry is always the dominant colour (if there are pixels); further colours
        follow only when they hold at least ``min_share`` of the votes.
        """
        out: list[tuple[str, float]] = []
        for name, share in self.votes(rgb).items():
            if not out or (share >= min_share and len(out) < max_colors):
                out.append((name, share))
        return out


_DEFAULT_NAMER_INSTANCE: ColorNamer | None = None


def default_namer() -> ColorNamer:
    """The process-wide namer of the default palette (its cache warms up across calls)."""
    global _DEFAULT_NAMER_INSTANCE
    if _DEFAULT_NAMER_INSTANCE is None:
        _DEFAULT_NAMER_INSTANCE = ColorNamer()
    return _DEFAULT_NAMER_INSTANCE


def color_votes(rgb: np.ndarray) -> dict[str, float]:
    """:meth:`ColorNamer.votes` with the default palette."""
    return default_namer().votes(rgb)


def name_colors(rgb: np.ndarray, max_colors: int = 2, min_share: float = 0.3) -> list[tuple[str, float]]:
    """:meth:`ColorNamer.name_colors` with the default palette."""
    return default_namer().name_colors(rgb, max_colors, min_share)


def name_color(rgb: np.ndarray) -> str | None:
    """The single dominant colour name of pixels ``rgb`` ((N, 3) uint8), or None when empty."""
    names = name_colors(rgb, max_colors=1)
    return names[0][0] if names else None
