"""Object detection: the :class:`Detector` protocol and what it returns (pure, no backend).

A detector turns one RGB frame into boxes with class ids and scores. The backends are named
in :mod:`daaam_cli.models.registry` (``make_detector``); the default, ``yolox``, runs a
COCO-80 YOLOX model through ``cv2.dnn`` (:mod:`daaam_cli.models.yolox_detector`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

COCO_CLASSES: tuple[str, ...] = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
    "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
    "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee",
    "skis", "snowboard", "sports ball", "kite", "baseball bat", "baseball glove", "skateboard", "surfboard",
    "tennis racket", "bottle", "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple",
    "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch",
    "potted plant", "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard",
    "cell phone", "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors",
    "teddy bear", "hair drier", "toothbrush",
)
"""The COCO-80 class names in the order of the detectors' class ids."""


@dataclass(frozen=True)
class Detections:
    """Detections in one frame: ``boxes_xyxy`` (N, 4) float32 pixels of the input image
    (x0, y0, x1, y1, exclusive max), ``class_ids`` (N,) int32 into ``classes``, ``scores`` (N,) float32."""

    boxes_xyxy: np.ndarray
    class_ids: np.ndarray
    scores: np.ndarray
    classes: tuple[str, ...] = COCO_CLASSES

    def __len__(self) -> int:
        return int(len(self.scores))

    def names(self) -> list[str]:
        return [self.classes[int(c)] for c in self.class_ids]

    @classmethod
    def empty(cls, classes: tuple[str, ...] = COCO_CLASSES) -> Detections:
        return cls(np.zeros((0, 4), np.float32), np.zeros(0, np.int32), np.zeros(0, np.float32), classes)


@runtime_checkable
class Detector(Protocol):
    """Detects objects in RGB frames."""

    name: str
    """Registry name of the backend."""
    classes: tuple[str, ...]
    """Class names by class id."""

    def detect(self, image_rgb: np.ndarray) -> Detections:
        """Detections in one (H, W, 3) uint8 RGB frame."""
        ...
