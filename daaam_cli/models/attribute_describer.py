"""The default describer: a factual sentence from pixels and 3D, no model.

"a red box-like object about 0.9 m tall and 0.5 m wide, standing on the floor near the table";
with a class from the detector the class comes first: "a white cup on the dining table, 9 cm tall".

* colour: shading-aware nearest named colour of the (slightly eroded) mask's pixels in
  CIELAB, see :mod:`daaam_cli.models.colors`; a second colour when it holds ≥ 30 %;
* size: from the fragment's world-frame extent (z up), in metres or centimetres;
* shape: flat / thin / tall / long / round / box-like from the extent ratios and how the
  mask fills its box;
* placement: what it stands on, or its height above the floor, and what is nearby.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from daaam_cli.models.colors import ColorNamer, default_namer
from daaam_cli.models.config import DescriberConfig
from daaam_cli.models.describer import DescribeItem
from daaam_cli.models.visual_prompt import mask_bbox

FLOOR_WORDS = frozenset({"floor", "the floor", "ground", "the ground"})
ON_FLOOR_MAX_M = 0.05
"""A fragment whose bottom is at most this high stands on the floor."""


@dataclass
class FragmentAttributes:
    """What the attribute describer found out about one fragment (lengths in metres)."""

    colors: list[tuple[str, float]] = field(default_factory=list)
    """(name, share) of the dominant colours, largest first."""
    shape: str | None = None
    """flat, thin, tall, long, round, box-like, or None when nothing stands out."""
    height_m: float | None = None
    width_m: float | None = None
    depth_m: float | None = None
    height_above_floor_m: float | None = None
    support: str | None = None
    nearby: list[str] = field(default_factory=list)
    class_name: str | None = None
    """What the detector says it is (e.g. 'cup'), or None."""

    @property
    def color(self) -> str | None:
        """The dominant colour name."""
        return self.colors[0][0] if self.colors else None


def mask_pixels(image: np.ndarray, mask: np.ndarray, erode_px: int = 2) -> np.ndarray:
    """(N, 3) uint8 pixels inside ``mask``, eroded by ``erode_px`` when enough pixels remain.

    Erosion drops the boundary pixels that mix the object with its background. ``image``
    and ``mask`` may be the full frame or any crop of it that holds the whole mask.
    """
    sub = mask
    if erode_px > 0 and sub.sum() >= 400:
        pad = np.pad(sub, erode_px).astype(np.uint8)
        eroded = cv2.erode(pad, np.ones((3, 3), np.uint8), iterations=erode_px)[erode_px:-erode_px, erode_px:-erode_px]
        if eroded.sum() >= 0.3 * sub.sum():
            sub = eroded.astype(bool)
    return image[sub]


def mask_fill(mask: np.ndarray) -> tuple[float, float]:
    """(fill, circularity) of a non-empty mask: area over its box area, and 4πA/P² of its largest contour."""
    x0, y0, x1, y1 = mask_bbox(mask)
    sub = mask[y0:y1, x0:x1]
    area = float(sub.sum())
    fill = area / float(sub.size)
    contours, _ = cv2.findContours(np.pad(sub, 1).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return fill, 0.0
    c = max(contours, key=cv2.contourArea)
    perimeter = cv2.arcLength(c, True)
    circ = 4.0 * np.pi * cv2.contourArea(c) / perimeter**2 if perimeter > 0 else 0.0
    return fill, float(circ)


def classify_shape(size_xyz_m: np.ndarray | None, fill: float, circularity: float,
                   bbox_aspect_hw: float) -> str | None:
    """Shape word from the world extent (z up) and the mask; ``bbox_aspect_hw`` = box height / width in pixels."""
    round_mask = 0.68 <= fill <= 0.86 and circularity >= 0.8 and 0.7 <= bbox_aspect_hw <= 1.45
    if size_xyz_m is not None:
        sx, sy, h = (float(v) for v in size_xyz_m)
        w, d = max(sx, sy), min(sx, sy)
        if w <= 0 or h <= 0:
            return None
        if h <= 0.25 * w:
            return "flat"
        if d <= 0.2 * min(w, h):
            return "thin"
        if h >= 2.0 * w:
            return "tall"
        if w >= 2.5 * max(d, h):
            return "long"
        if round_mask and max(w, h) <= 1.5 * min(w, h):
            return "round"
        if fill >= 0.85 and max(w, h, d) <= 2.5 * min(w, h, d):
            return "box-like"
        return None
    if bbox_aspect_hw >= 2.5:
        return "tall"
    if bbox_aspect_hw <= 0.4:
        return "long"
    if round_mask:
        return "round"
    if fill >= 0.9:
        return "box-like"
    return None


def format_length(m: float) -> str:
    """'0.9 m', '1.5 m', '12 cm' — rounded the way a person says it."""
    if m >= 1.0:
        return f"{m:.1f} m"
    if m >= 0.095:
        return f"{round(m, 2):.2f}".rstrip("0").rstrip(".") + " m"
    return f"{max(1, round(m * 100))} cm"


def _the(noun: str) -> str:
    text = noun.strip()
    low = text.lower()
    if low.startswith(("the ", "a ", "an ", "another ", "this ", "that ", "my ", "some ")):
        return text
    return "the " + text


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def fragment_attributes(item: DescribeItem, namer: ColorNamer | None = None) -> FragmentAttributes:
    """Measure colour, shape, size and placement of one fragment."""
    namer = namer or default_namer()
    attrs = FragmentAttributes(height_above_floor_m=item.height_above_floor_m, support=item.support,
                               nearby=list(item.nearby), class_name=item.class_name)
    try:
        x0, y0, x1, y1 = mask_bbox(item.mask)
    except ValueError:  # empty mask
        return attrs
    sub = item.mask[y0:y1, x0:x1]
    attrs.colors = namer.name_colors(mask_pixels(item.image[y0:y1, x0:x1], sub))
    fill, circ = mask_fill(sub)
    size = None
    if item.size_xyz_m is not None:
        size = np.asarray(item.size_xyz_m, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(size)):
            size = None
    if size is not None:
        attrs.height_m = float(size[2])
        attrs.width_m = float(max(size[0], size[1]))
        attrs.depth_m = float(min(size[0], size[1]))
    attrs.shape = classify_shape(size, fill, circ, (y1 - y0) / max(x1 - x0, 1))
    return attrs


def _placement(attrs: FragmentAttributes) -> list[str]:
    """'on the table', '0.8 m above the floor', 'standing on the floor', ... (possibly empty)."""
    placement = []
    support = attrs.support.strip() if attrs.support else None
    h = attrs.height_above_floor_m
    if support and support.lower() not in FLOOR_WORDS:
        placement.append(f"on {_the(support)}")
        if h is not None and h > ON_FLOOR_MAX_M:
            placement.append(f"{format_length(h)} above the floor")
    elif (support and support.lower() in FLOOR_WORDS) or (h is not None and h <= ON_FLOOR_MAX_M):
        placement.append("lying on the floor" if attrs.shape == "flat" else "standing on the floor")
    elif h is not None:
        placement.append(f"{format_length(h)} above the floor")
    return placement


def _near(attrs: FragmentAttributes) -> str | None:
    near = [n for n in attrs.nearby if n and n.strip()][:2]
    return "near " + " and ".join(_the(n) for n in near) if near else None


def format_description(attrs: FragmentAttributes) -> str:
    """The sentence for ``attrs``, e.g. 'a red box-like object about 0.9 m tall and 0.5 m wide, ...',
    or with a class 'a white cup on the dining table, 9 cm tall'."""
    if attrs.class_name:
        return _format_classified(attrs)
    words = []
    if attrs.colors:
        words.append(" and ".join(name for name, _ in attrs.colors))
    if attrs.shape:
        words.append(attrs.shape)
    words.append("object")
    head = " ".join(words)
    text = f"{_article(head)} {head}"
    if attrs.height_m is not None and attrs.width_m is not None:
        if attrs.shape == "flat":
            text += f" about {format_length(attrs.width_m)} long and {format_length(attrs.depth_m or 0.0)} wide"
        elif attrs.shape == "long":
            text += f" about {format_length(attrs.width_m)} long and {format_length(attrs.height_m)} tall"
        else:
            text += f" about {format_length(attrs.height_m)} tall and {format_length(attrs.width_m)} wide"
    placement = _placement(attrs)
    near = _near(attrs)
    if near:
        if placement:
            placement[-1] += " " + near
        else:
            placement.append(near)
    if placement:
        text += ", " + ", ".join(placement)
    return text


def _format_classified(attrs: FragmentAttributes) -> str:
    """'a white cup on the dining table, 9 cm tall': class first, then where it is, then its size."""
    colour = attrs.colors[0][0] if attrs.colors else None
    head = f"{colour} {attrs.class_name}" if colour else str(attrs.class_name)
    text = f"{_article(head)} {head}"
    placement = _placement(attrs)
    near = _near(attrs)
    if placement:
        text += " " + placement[0]
        if near:
            text += " " + near
    elif near:
        text += " " + near
    rest = placement[1:] if not attrs.support else []  # "on the table" says enough of its height
    if attrs.height_m is not None and attrs.width_m is not None:
        if attrs.shape == "flat":
            rest.append(f"{format_length(attrs.width_m)} long and {format_length(attrs.depth_m or 0.0)} wide")
        else:
            rest.append(f"{format_length(attrs.height_m)} tall")
    if rest:
        text += ", " + ", ".join(rest)
    return text


class AttributeDescriber:
    """Describes fragments from their pixels and 3D context (CPU, deterministic, no model)."""

    name = "attributes"
    max_batch = 4096
    names_classes = True  # a classed item reads "a white cup on ...", see models.describer.names_classes

    def __init__(self, namer: ColorNamer | None = None) -> None:
        self.namer = namer or default_namer()

    @classmethod
    def from_config(cls, cfg: DescriberConfig) -> AttributeDescriber:
        return cls()

    def attributes(self, items: list[DescribeItem]) -> list[FragmentAttributes]:
        """The measured attributes of each item."""
        return [fragment_attributes(it, self.namer) for it in items]

    def describe(self, items: list[DescribeItem]) -> list[str]:
        return [format_floor(a, it) if it.kind == "floor" else format_description(a)
                for a, it in zip(self.attributes(items), items, strict=True)]


def format_floor(attrs: FragmentAttributes, item: DescribeItem) -> str:
    """A place's floor patch: 'a gray floor area' (its size is a place attribute, and leaving
    it out keeps the features of one room's places alike)."""
    colour = " and ".join(name for name, _ in attrs.colors) if attrs.colors else ""
    head = f"{colour} floor area".strip()
    return f"{_article(head)} {head}"
