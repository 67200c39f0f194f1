"""How a fragment is shown to a vision model: focal crops, highlighted masks, RGBA images.

Pure numpy / OpenCV; the only encoding is PNG bytes (for endpoints), in memory.
"""

from __future__ import annotations

import io

import cv2
import numpy as np

HIGHLIGHT_RGB = (0, 255, 0)
"""Outline colour of the highlighted fragment (green: the usual set-of-marks convention)."""


def mask_bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) pixel box of a non-empty bool mask, ``x1``/``y1`` exclusive."""
    ys = np.flatnonzero(mask.any(axis=1))
    xs = np.flatnonzero(mask.any(axis=0))
    if len(ys) == 0:
        raise ValueError("empty mask: nothing to describe")
    return int(xs[0]), int(ys[0]), int(xs[-1]) + 1, int(ys[-1]) + 1


def focal_box(mask: np.ndarray, context: float = 1.0, min_side_px: int = 48) -> tuple[int, int, int, int]:
    """The mask's box grown by ``context`` × its size on every side (DAM's focal crop), clipped.

    The box is at least ``min_side_px`` on each side before growing, so tiny fragments keep
    enough surroundings to be recognisable.
    """
    h, w = mask.shape
    x0, y0, x1, y1 = mask_bbox(mask)
    bw, bh = max(x1 - x0, min_side_px), max(y1 - y0, min_side_px)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    half_w, half_h = bw * (0.5 + context), bh * (0.5 + context)
    return (max(0, int(np.floor(cx - half_w))), max(0, int(np.floor(cy - half_h))),
            min(w, int(np.ceil(cx + half_w))), min(h, int(np.ceil(cy + half_h))))


def highlight(image: np.ndarray, mask: np.ndarray, dim: float = 0.45,
              outline_rgb: tuple[int, int, int] = HIGHLIGHT_RGB, thickness_px: int = 2) -> np.ndarray:
    """(H, W, 3) uint8 copy of ``image`` with the outside of ``mask`` dimmed and its contour drawn."""
    out = image.astype(np.float32)
    out[~mask] *= dim
    out = np.clip(out, 0, 255).astype(np.uint8)
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(out, contours, -1, outline_rgb, thickness_px)
    return out


def focal_prompt_image(image: np.ndarray, mask: np.ndarray, context: float = 1.0,
                       min_side_px: int = 48, dim: float = 0.45) -> np.ndarray:
    """The highlighted focal crop (h, w, 3) uint8 that a generic vision-language model sees."""
    x0, y0, x1, y1 = focal_box(mask, context, min_side_px)
    return highlight(image[y0:y1, x0:x1], mask[y0:y1, x0:x1], dim=dim)


def masked_crop(image: np.ndarray, mask: np.ndarray, background: int = 127, pad_frac: float = 0.1) -> np.ndarray:
    """Square crop (s, s, 3) uint8 of the mask's box (padded) with the background set to gray."""
    h, w = mask.shape
    x0, y0, x1, y1 = mask_bbox(mask)
    side = int(np.ceil(max(x1 - x0, y1 - y0) * (1.0 + 2 * pad_frac)))
    cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
    out = np.full((side, side, 3), background, dtype=np.uint8)
    sx0, sy0 = cx - side // 2, cy - side // 2
    ix0, iy0, ix1, iy1 = max(sx0, 0), max(sy0, 0), min(sx0 + side, w), min(sy0 + side, h)
    crop = image[iy0:iy1, ix0:ix1].copy()
    crop[~mask[iy0:iy1, ix0:ix1]] = background
    out[iy0 - sy0:iy1 - sy0, ix0 - sx0:ix1 - sx0] = crop
    return out


def rgba_png(image: np.ndarray, mask: np.ndarray) -> bytes:
    """PNG bytes of the full frame with the mask as alpha channel (255 inside, 0 outside).

    This is the image layout DAM's OpenAI-compatible server expects.
    """
    from PIL import Image

    rgba = np.dstack([image, np.where(mask, 255, 0).astype(np.uint8)])
    buf = io.BytesIO()
    Image.fromarray(rgba).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def rgb_png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 RGB image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()
