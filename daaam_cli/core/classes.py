"""Object classes from detections: votes of masks for the boxes they overlap, and class words (pure).

A fragment's mask in a frame votes for the class of every detection box it overlaps well
from both sides: the share of the mask inside the box (a mug's mask lies inside the mug's
box, a table top's only partly inside a mug's box) times the share of the box the mask
covers (a mug's mask covers little of the dining table's box). A vote weighs
``score × overlap``. A fragment's (or an object's) class is the class with the largest
summed weight, when that weight is at least ``min_support`` and at least ``min_share`` of
all its votes; otherwise it has none.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from daaam_cli.core.config_fields import doc


@dataclass
class ClassVoteParams:
    """When a mask votes for a box's class, and when votes name a class."""

    min_overlap: float = field(default=0.2, metadata=doc(
        "A mask votes for a box when (mask share inside the box) × (box share covered by the mask) is at "
        "least this."))
    min_support: float = field(default=0.3, metadata=doc(
        "A class needs at least this summed vote weight (score × overlap) to name a fragment or object."))
    min_share: float = field(default=0.5, metadata=doc(
        "... and at least this share of all the class votes it got."))
    min_frames: int = field(default=2, metadata=doc(
        "A class counts for a fragment only with votes from at least this many frames (one stray detection "
        "does not name anything)."))
    conflict_min_support: float = field(default=0.6, metadata=doc(
        "Two fragments whose votes name different classes never merge when both classes have at least this "
        "summed weight (confident: about two good detections each); weaker disagreements do not block a merge."))
    conflict_outvoted_share: float = field(default=0.8, metadata=doc(
        "... unless the two are of a size and in one place (merged as twins or revisits) and, their votes taken "
        "together, one class holds at least this share: the other is outvoted, the detector's slip on one object "
        "seen from another side (a cabinet called a chair once beside five votes for refrigerator), not a second "
        "object. A mug on a table is outvoted by the table's size alone, so parts never are (1: never outvoted)."))


@dataclass(frozen=True)
class ClassVote:
    class_id: int
    weight: float  # score × overlap
    score: float  # the detection's score
    overlap: float  # mask share in box × box share covered


def box_pixels(box: np.ndarray, w: int, h: int) -> tuple[int, int, int, int]:
    """A float box (x0, y0, x1, y1) as integer pixel bounds clipped to a (h, w) image (x1, y1 exclusive)."""
    x0, y0 = max(int(np.floor(box[0])), 0), max(int(np.floor(box[1])), 0)
    x1, y1 = min(int(np.ceil(box[2])), w), min(int(np.ceil(box[3])), h)
    return x0, y0, x1, y1


def mask_box_shares(mask: np.ndarray, area: int, box: tuple[int, int, int, int],
                    valid: np.ndarray | None = None) -> tuple[float, float]:
    """(share of the mask inside ``box``, share of ``box`` covered by the mask); ``area`` is the
    mask's pixel count. With ``valid`` the box share is over the box's pixels with depth (at
    least a quarter of the box)."""
    x0, y0, x1, y1 = box
    if x1 <= x0 or y1 <= y0 or area == 0:
        return 0.0, 0.0
    inside = int(np.count_nonzero(mask[y0:y1, x0:x1]))
    box_px = (x1 - x0) * (y1 - y0)
    if valid is not None:
        box_px = max(int(np.count_nonzero(valid[y0:y1, x0:x1])), box_px // 4, 1)
    return inside / area, min(1.0, inside / box_px)


def mask_votes(mask: np.ndarray, boxes_xyxy: np.ndarray, class_ids: np.ndarray, scores: np.ndarray,
               min_overlap: float, valid: np.ndarray | None = None) -> list[ClassVote]:
    """Votes of one (H, W) bool mask for the detection boxes (N, 4) pixels it overlaps; one per box
    at most, best first. ``valid`` (H, W) bool, the pixels with depth: a mask can only cover those,
    so the box share covered is taken over the box's valid pixels (at least a quarter of the box;
    a television's black screen has no depth, its frame does)."""
    area = int(np.count_nonzero(mask))
    if area == 0 or len(scores) == 0:
        return []
    h, w = mask.shape
    votes = []
    for box, cid, score in zip(np.asarray(boxes_xyxy), np.asarray(class_ids), np.asarray(scores), strict=True):
        in_share, cover = mask_box_shares(mask, area, box_pixels(box, w, h), valid)
        overlap = in_share * cover
        if overlap > 0 and overlap >= min_overlap:
            votes.append(ClassVote(int(cid), float(score) * overlap, float(score), overlap))
    return sorted(votes, key=lambda v: -v.weight)


CLASS_MAX_SIZE_M: dict[str, float] = {
    "cup": 0.3, "bottle": 0.5, "wine glass": 0.35, "bowl": 0.5, "book": 0.6, "cell phone": 0.3, "remote": 0.4,
    "mouse": 0.25, "keyboard": 0.8, "laptop": 0.6, "clock": 0.6, "vase": 0.8, "scissors": 0.35, "toothbrush": 0.3,
    "spoon": 0.3, "fork": 0.3, "knife": 0.4, "banana": 0.35, "apple": 0.2, "orange": 0.2, "sports ball": 0.4,
    "teddy bear": 1.0, "potted plant": 2.0, "tv": 2.5, "microwave": 0.9, "toaster": 0.5, "sink": 1.5,
    "chair": 1.5, "bench": 2.5, "couch": 3.5, "bed": 3.0, "dining table": 3.5, "toilet": 1.0, "oven": 1.2,
    "refrigerator": 2.2, "suitcase": 1.2, "backpack": 0.8, "handbag": 0.6, "umbrella": 1.5, "person": 2.2,
}
"""Largest plausible side of a COCO class's object, metres: a fragment much larger (twice this)
does not get that class (a track that swept across the table top is no cup)."""


def plausible_classes(weights: Mapping[Any, float], largest_side_m: float | None,
                      names: tuple[str, ...] | None = None) -> dict[Any, float]:
    """``weights`` without the classes a fragment of ``largest_side_m`` cannot be. Classes are ids
    into ``names``, or names themselves when ``names`` is None."""
    if largest_side_m is None or not np.isfinite(largest_side_m):
        return dict(weights)

    def name(c: Any) -> str:
        return c if names is None else (names[c] if 0 <= c < len(names) else "")

    return {c: w for c, w in weights.items() if largest_side_m <= 2.0 * CLASS_MAX_SIZE_M.get(name(c), np.inf)}


def tally(votes: Iterable[tuple[int, float]]) -> dict[int, float]:
    """Summed weight per class id of (class id, weight) pairs."""
    out: dict[int, float] = {}
    for cid, weight in votes:
        out[int(cid)] = out.get(int(cid), 0.0) + float(weight)
    return out


def resolve_class(weights: Mapping[Any, float], params: ClassVoteParams) -> tuple[Any, float] | None:
    """(class, share of the votes) of the winning class (an id or a name, as the keys are; ties go
    to the smallest), or None without enough support."""
    if not weights:
        return None
    total = float(sum(weights.values()))
    cid, best = max(sorted(weights.items()), key=lambda kv: kv[1])
    if best < params.min_support or total <= 0 or best / total < params.min_share:
        return None
    return cid, best / total


def classes_conflict(wa: Mapping[Any, float], wb: Mapping[Any, float], cp: ClassVoteParams | None,
                     alike: bool = False, min_support: float | None = None) -> bool:
    """Whether two sets of votes name different classes, each confidently (``conflict_min_support``,
    or ``min_support`` when given: a caller with stronger evidence that the two are one thing asks
    for more confidence before their classes keep them apart).
    For two ``alike`` things (of a size, in one place: two looks at one object, not a mug on the
    table that outvotes it by its size alone) also neither outvoted by the other
    (``conflict_outvoted_share`` of the votes of both together)."""
    if cp is None:
        return False
    ca, cb = resolve_class(wa, cp), resolve_class(wb, cp)
    if ca is None or cb is None or ca[0] == cb[0]:
        return False
    if min(wa[ca[0]], wb[cb[0]]) < (cp.conflict_min_support if min_support is None else min_support):
        return False
    if not alike or cp.conflict_outvoted_share >= 1.0:
        return True
    together = add_weights(wa, wb)
    return max(together.values()) < cp.conflict_outvoted_share * float(sum(together.values()))


def add_weights(a: Mapping[Any, float], b: Mapping[Any, float]) -> dict[Any, float]:
    """Two sets of votes summed, class by class (``a``'s classes first, then ``b``'s new ones)."""
    out = dict(a)
    for k, v in b.items():
        out[k] = out.get(k, 0.0) + v
    return out


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """(N, 3) (r, g, b) / (r + g + b) of each colour (black: 0): colour without brightness,
    which lighting and viewpoint change less."""
    c = np.asarray(rgb, dtype=np.float64)
    return c / np.maximum(c.sum(axis=-1, keepdims=True), 1.0)


def mean_chromaticity(rgb: np.ndarray) -> np.ndarray | None:
    """:func:`chromaticity` averaged over the points (3,), or None without points."""
    if len(rgb) == 0:
        return None
    return chromaticity(rgb).mean(axis=0)


class ClassTally:
    """Votes of many fragments: the summed weight and the frames of the votes, per fragment and class
    (classes are ids or names, as the caller keeps them)."""

    def __init__(self) -> None:
        self._weight: dict[int, dict[Any, float]] = {}
        self._frames: dict[int, dict[Any, set[int]]] = {}

    def add(self, fragment_id: int, cls: Any, weight: float, frame_index: int) -> None:
        w = self._weight.setdefault(int(fragment_id), {})
        w[cls] = w.get(cls, 0.0) + float(weight)
        self._frames.setdefault(int(fragment_id), {}).setdefault(cls, set()).add(int(frame_index))

    def fragments(self) -> list[int]:
        return sorted(self._weight)

    def weights(self, fragment_id: int, min_frames: int = 1) -> dict[Any, float]:
        """Summed weight per class of the fragment, for the classes voted for in ``min_frames`` frames."""
        frames = self._frames.get(int(fragment_id), {})
        return {c: w for c, w in self._weight.get(int(fragment_id), {}).items() if len(frames[c]) >= min_frames}


def fragment_classes(votes: Iterable[tuple[int, int, float, int]], params: ClassVoteParams) -> dict[int, tuple[int, float]]:
    """Fragment id → (class id, share) of (fragment id, class id, weight, frame index) vote rows, for
    the fragments whose votes name a class."""
    counts = ClassTally()
    for fid, cid, weight, frame in votes:
        counts.add(fid, int(cid), weight, frame)
    out = {}
    for fid in counts.fragments():
        found = resolve_class(counts.weights(fid, params.min_frames), params)
        if found is not None:
            out[fid] = found
    return out


SYNONYMS: dict[str, tuple[str, ...]] = {
    "cup": ("mug",),
    "tv": ("monitor", "screen", "television"),
    "couch": ("sofa",),
    "dining table": ("table",),
    "potted plant": ("plant",),
    "cell phone": ("phone",),
    "laptop": ("notebook computer",),
    "refrigerator": ("fridge",),
    "book": ("magazine",),
    "bottle": ("flask",),
    "mouse": ("computer mouse",),
    "remote": ("remote control",),
    "sink": ("basin",),
    "person": ("people", "human"),
}
"""COCO name → the words people also use for it, seen by the text embedding (search "a mug"
finds cups)."""


def embedding_text(text: str, class_name: str | None) -> str:
    """What the text embedder sees for a description: the text, and the class's other names."""
    other = SYNONYMS.get(class_name or "", ())
    return f"{text} ({', '.join(other)})" if other else text


_SHAPES = "flat|thin|tall|long|round|box-like"
_ATTRIBUTE_HEAD = re.compile(rf"^(a|an) ((?!(?:{_SHAPES}) )[a-z-]+ (?:and [a-z-]+ )?)?(?:(?:{_SHAPES}) )?object\b")


def name_the_class(text: str, class_name: str | None) -> str:
    """An attribute description ('a black object about 0.23 m tall, ...') with the class as its
    noun ('a black chair about 0.23 m tall, ...'), once the class is known; other texts unchanged."""
    if not class_name:
        return text
    m = _ATTRIBUTE_HEAD.match(text)
    if m is None:
        return text
    head = f"{m.group(2) or ''}{class_name}"
    article = "an" if head[:1] in "aeiou" else "a"
    return f"{article} {head}{text[m.end():]}"


def _word_pattern(words: Iterable[str]) -> re.Pattern[str]:
    alts = sorted({w for w in words}, key=len, reverse=True)
    return re.compile(r"\b(" + "|".join(re.escape(w) for w in alts) + r")(?:e?s)?\b")


def query_classes(text: str, names: Iterable[str]) -> set[str]:
    """The class among ``names`` (COCO names) that ``text`` is about: the first one it mentions, by
    name, plural or a word of :data:`SYNONYMS` ("a mug on the table" → {"cup"}, "the sofa" →
    {"couch"}, "a screen" → {"tv"}); empty when it names none."""
    low = text.lower()
    first: tuple[int, int, str] | None = None
    for name in names:
        m = _word_pattern((name, *SYNONYMS.get(name, ()))).search(low)
        if m is not None and (first is None or (m.start(), -len(m.group(0))) < first[:2]):
            first = (m.start(), -len(m.group(0)), name)
    return {first[2]} if first else set()
