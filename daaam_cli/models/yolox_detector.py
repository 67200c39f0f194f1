"""The ``yolox`` detector backend: a COCO-80 YOLOX ONNX model run through ``cv2.dnn``.

The model (YOLOX-Nano by default, ``daaam models fetch yolox-nano``) takes one
``1×3×S×S`` float32 **BGR 0–255** image (no mean/std), letterboxed: resized by
``r = min(S/h, S/w)``, top-left aligned, padded with 114. It returns the **raw** head
output ``1×N×85``: per anchor point ``[x, y, log w, log h, objectness, 80 class
probabilities]`` on the grids of strides 8, 16 and 32 (``N = Σ (S/stride)²``, 3549 at 416).

The pure steps (:func:`letterbox`, :func:`decode_yolox`, :func:`nms`,
:func:`postprocess`) need no model; :class:`YoloxDetector` joins them around the network.
Threads are left to the caller (``cv2.setNumThreads`` is not set here).
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import cv2
import numpy as np

from daaam_cli.errors import ModelFileError, ModelMissingError
from daaam_cli.models.config import DetectorConfig
from daaam_cli.models.detector import COCO_CLASSES, Detections

STRIDES: tuple[int, ...] = (8, 16, 32)
"""Strides of the YOLOX head's three grids."""

PAD_VALUE = 114
"""Letterbox padding value (YOLOX's preprocessing)."""

NUM_CLASSES = len(COCO_CLASSES)


def letterbox(image_bgr: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """The network input of one (H, W, 3) uint8 BGR image: ``(blob, r)``.

    ``blob`` is (1, 3, size, size) float32 BGR 0–255 (no normalisation): the image resized by
    ``r = min(size/h, size/w)``, placed at the top-left corner, the rest filled with 114.
    Boxes found in the blob map back to the image by dividing by ``r``.
    """
    h, w = image_bgr.shape[:2]
    r = min(size / h, size / w)
    nw, nh = min(size, max(1, int(w * r))), min(size, max(1, int(h * r)))
    padded = np.full((size, size, 3), PAD_VALUE, np.uint8)
    if (nw, nh) == (w, h):
        padded[:nh, :nw] = image_bgr
    else:
        padded[:nh, :nw] = cv2.resize(image_bgr, (nw, nh), interpolation=cv2.INTER_LINEAR)
    blob = np.ascontiguousarray(padded.transpose(2, 0, 1)[None], dtype=np.float32)
    return blob, float(r)


@functools.lru_cache(maxsize=8)
def _grids(input_size: int, strides: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Anchor-point grid offsets (N, 2) and strides (N, 1), float32, built once per input size."""
    cells, steps = [], []
    for s in strides:
        n = input_size // s
        ys, xs = np.mgrid[0:n, 0:n]
        cells.append(np.stack([xs.ravel(), ys.ravel()], axis=1))
        steps.append(np.full((n * n, 1), s))
    grid = np.concatenate(cells).astype(np.float32)
    stride = np.concatenate(steps).astype(np.float32)
    grid.flags.writeable = False
    stride.flags.writeable = False
    return grid, stride


def num_anchors(input_size: int, strides: tuple[int, ...] = STRIDES) -> int:
    """Number of anchor points of the head at ``input_size`` (3549 at 416)."""
    return int(sum((input_size // s) ** 2 for s in strides))


def decode_yolox(raw: np.ndarray, input_size: int,
                 strides: tuple[int, ...] = STRIDES) -> tuple[np.ndarray, np.ndarray]:
    """Decode the raw head output (N, 85) or (1, N, 85).

    Returns ``boxes_xyxy`` (N, 4) float32 in network-input pixels and ``scores`` (N, 80)
    float32 = objectness × class probability.
    """
    out = _rows(raw)
    grid, stride = _grids(int(input_size), tuple(strides))
    _check_rows(out, raw, len(grid), input_size)
    return _decode_rows(out, grid, stride)


def _rows(raw: np.ndarray) -> np.ndarray:
    out = np.asarray(raw, dtype=np.float32)
    return out[0] if out.ndim == 3 and out.shape[0] == 1 else out


def _check_rows(out: np.ndarray, raw: np.ndarray, n: int, input_size: int) -> None:
    if out.ndim != 2 or out.shape[1] < 5 or out.shape[0] != n:
        raise ValueError(f"raw YOLOX output of shape {tuple(np.shape(raw))} does not fit input size "
                         f"{input_size} (expected ({n}, 5 + classes))")


def _decode_rows(out: np.ndarray, grid: np.ndarray, stride: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (xyxy, input pixels) and objectness × class scores of head rows ``out`` at ``grid``/``stride``."""
    centre = (out[:, 0:2] + grid) * stride
    half = np.exp(out[:, 2:4]) * stride * np.float32(0.5)
    boxes = np.concatenate([centre - half, centre + half], axis=1)
    scores = out[:, 4:5] * out[:, 5:]
    return boxes.astype(np.float32, copy=False), scores.astype(np.float32, copy=False)


def _nms_numpy(boxes: np.ndarray, class_ids: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Greedy class-aware NMS in numpy (classes kept apart by offsetting their boxes)."""
    if len(scores) == 0:
        return np.zeros(0, np.int64)
    b = boxes.astype(np.float64)
    offset = (float(b.max()) - float(b.min()) + 1.0) * class_ids.astype(np.float64)[:, None]
    b = b + offset
    area = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    order = np.argsort(-scores, kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        iw = np.clip(np.minimum(b[i, 2], b[rest, 2]) - np.maximum(b[i, 0], b[rest, 0]), 0, None)
        ih = np.clip(np.minimum(b[i, 3], b[rest, 3]) - np.maximum(b[i, 1], b[rest, 1]), 0, None)
        inter = iw * ih
        union = area[i] + area[rest] - inter
        overlap = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
        order = rest[overlap <= iou]
    return np.asarray(keep, np.int64)


def nms(boxes: np.ndarray, class_ids: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Class-aware non-maximum suppression: indices of the kept boxes, best score first.

    ``boxes`` (N, 4) xyxy, ``class_ids`` (N,), ``scores`` (N,). Uses
    ``cv2.dnn.NMSBoxesBatched`` when this OpenCV has it, else a numpy fallback.
    """
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    class_ids = np.asarray(class_ids).reshape(-1).astype(np.int32)
    scores = np.asarray(scores, np.float32).reshape(-1)
    if len(scores) == 0:
        return np.zeros(0, np.int64)
    batched = getattr(cv2.dnn, "NMSBoxesBatched", None)
    if batched is None:
        keep = _nms_numpy(boxes, class_ids, scores, iou)
    else:
        xywh = np.concatenate([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]], axis=1).astype(np.float64)
        keep = np.asarray(batched(xywh, scores, class_ids, -np.inf, float(iou)), np.int64).reshape(-1)
    return keep[np.argsort(-scores[keep], kind="stable")]


def postprocess(raw: np.ndarray, ratio: float, image_shape: tuple[int, ...], input_size: int,
                score_threshold: float, nms_iou: float, classes: tuple[str, ...] = COCO_CLASSES,
                strides: tuple[int, ...] = STRIDES) -> Detections:
    """Raw head output → :class:`Detections` in image pixels: decode, best class per anchor,
    ``score >= score_threshold``, class-aware NMS, divide by ``ratio``, clip to the image,
    sorted by score descending."""
    out = _rows(raw)
    grid, stride = _grids(int(input_size), tuple(strides))
    _check_rows(out, raw, len(grid), input_size)
    # a class probability is at most 1, so only anchors whose objectness reaches the threshold can
    # score above it: decode those rows only
    rows = np.flatnonzero(out[:, 4] >= score_threshold)
    if rows.size == 0:
        return Detections.empty(classes)
    boxes, scores = _decode_rows(out[rows], grid[rows], stride[rows])
    class_ids = scores.argmax(axis=1)
    best = np.take_along_axis(scores, class_ids[:, None], axis=1)[:, 0]
    mask = best >= score_threshold
    if not mask.any():
        return Detections.empty(classes)
    boxes, class_ids, best = boxes[mask], class_ids[mask], best[mask]
    keep = nms(boxes, class_ids, best, nms_iou)
    h, w = image_shape[:2]
    xyxy = boxes[keep] / np.float32(ratio)
    np.clip(xyxy[:, 0::2], 0, w, out=xyxy[:, 0::2])
    np.clip(xyxy[:, 1::2], 0, h, out=xyxy[:, 1::2])
    return Detections(xyxy.astype(np.float32), class_ids[keep].astype(np.int32),
                      best[keep].astype(np.float32), classes)


def _short_cv2_reason(err: Exception) -> str:
    """The gist of a cv2.error: its message without the 'OpenCV(x) file:line: error: (-n:kind)' prefix."""
    text = " ".join(str(err).split())
    m = re.search(r"error: \(-?\d+:([^)]*)\)\s*(.*?)(?: in function '[^']*')?$", text)
    if m:
        detail = m.group(2).strip()
        detail = re.sub(r"\s*:\s*\S+\.onnx\b", "", detail)  # the path is named already
        text = detail or m.group(1).strip()
    return text[:160]


def _known_size(path: Path, model: str | None) -> int | None:
    """Expected byte size of ``path`` from the model registry (by model name, else by file name)."""
    from daaam_cli.models.files import MODEL_FILES

    if model in MODEL_FILES:
        return MODEL_FILES[model].size_bytes
    for entry in MODEL_FILES.values():
        if entry.file_name == path.name:
            return entry.size_bytes
    return None


class YoloxDetector:
    """COCO-80 YOLOX detector through ``cv2.dnn`` (CPU).

    Loading reads the ONNX file and runs one forward pass on zeros to check the output shape;
    an unreadable or wrong file raises :class:`~daaam_cli.errors.ModelFileError` (one line).
    """

    name = "yolox"
    classes: tuple[str, ...] = COCO_CLASSES

    def __init__(self, path: Path, input_size: int = 416, score_threshold: float = 0.3,
                 nms_iou: float = 0.45, *, model: str | None = None) -> None:
        self.path = Path(path)
        self.input_size = int(input_size)
        self.score_threshold = float(score_threshold)
        self.nms_iou = float(nms_iou)
        self.net = self._load(self.path, self.input_size, model)

    @staticmethod
    def _load(path: Path, input_size: int, model: str | None) -> cv2.dnn.Net:
        if not path.is_file():
            raise ModelFileError(f"model file '{path}' does not exist")
        try:
            net = cv2.dnn.readNetFromONNX(str(path))
        except cv2.error as err:
            size = path.stat().st_size
            expected = _known_size(path, model)
            if expected is not None and size != expected:
                why = f"truncated or corrupt: {size:,} of {expected:,} bytes?"
            else:
                why = f"{size:,} bytes; {_short_cv2_reason(err)}"
            raise ModelFileError(f"model file '{path}' is not a readable ONNX model ({why})") from None
        n = num_anchors(input_size)
        want = (1, n, 5 + NUM_CLASSES)
        try:
            net.setInput(np.zeros((1, 3, input_size, input_size), np.float32))
            out = net.forward()
        except cv2.error as err:
            raise ModelFileError(
                f"model file '{path}' does not run on a 1x3x{input_size}x{input_size} input "
                f"({_short_cv2_reason(err)}); expected a YOLOX COCO-80 model with output {want}") from None
        found = tuple(int(d) for d in np.shape(out))
        if found != want:
            raise ModelFileError(
                f"model file '{path}' is not a YOLOX COCO-80 model for input size {input_size}: "
                f"expected output {want}, found {found}")
        return net

    @classmethod
    def from_config(cls, cfg: DetectorConfig) -> YoloxDetector:
        """The detector ``cfg`` names; the weights come from :func:`daaam_cli.models.files.locate`.

        A looked-up file (no ``cfg.model_path``) that fails to load raises
        :class:`~daaam_cli.errors.ModelMissingError` (callers warn and go on); an explicit one
        raises :class:`~daaam_cli.errors.ModelFileError`.
        """
        from daaam_cli.models import files

        path = files.locate(cfg.model, cfg.model_path)
        try:
            return cls(path, input_size=cfg.input_size, score_threshold=cfg.score_threshold,
                       nms_iou=cfg.nms_iou, model=cfg.model)
        except ModelMissingError:
            raise
        except ModelFileError as err:
            if cfg.model_path:
                raise
            raise ModelMissingError(f"{err}; fetch it again with: daaam models fetch {cfg.model}") from None

    def prepare(self, image_rgb: np.ndarray) -> tuple[np.ndarray, float]:
        """The network input of one RGB frame: ``(blob, r)`` (see :func:`letterbox`)."""
        image = np.asarray(image_rgb)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"detect wants an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
        return letterbox(cv2.cvtColor(image, cv2.COLOR_RGB2BGR), self.input_size)

    def detect(self, image_rgb: np.ndarray) -> Detections:
        """Detections in one (H, W, 3) uint8 RGB frame, boxes in its pixels, best score first."""
        blob, r = self.prepare(image_rgb)
        self.net.setInput(blob)
        raw = self.net.forward()
        return postprocess(raw, r, image_rgb.shape, self.input_size, self.score_threshold, self.nms_iou,
                           self.classes)
