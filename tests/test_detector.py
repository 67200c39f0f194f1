"""The ``yolox`` detector backend: pure letterbox / decode / NMS steps on synthetic data, the real
YOLOX-Nano weights on real 7-Scenes frames, and the loading errors of bad or absent files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import shared_data

from daaam_cli.errors import ModelFileError, ModelMissingError
from daaam_cli.models.config import DetectorConfig
from daaam_cli.models.detector import COCO_CLASSES, Detections, Detector
from daaam_cli.models.registry import make_detector
from daaam_cli.models.yolox_detector import (
    YoloxDetector,
    _nms_numpy,
    decode_yolox,
    letterbox,
    nms,
    postprocess,
)

SHARED_MODELS = Path(__file__).resolve().parents[2] / "shared" / "models"
MODEL = SHARED_MODELS / "yolox_nano.onnx"

CUP, BOWL, BOTTLE, TABLE, PERSON = (COCO_CLASSES.index(n) for n in ("cup", "bowl", "bottle", "dining table", "person"))


def model_file() -> Path:
    if not MODEL.is_file():
        pytest.skip(f"YOLOX-Nano weights '{MODEL}' are absent (expected ../shared/models beside the repository)")
    return MODEL


@pytest.fixture(scope="module")
def detector() -> YoloxDetector:
    return YoloxDetector(model_file())


def frame_rgb(index: int) -> np.ndarray:
    from frames_7scenes import load_frame

    return load_frame(shared_data("7scenes_redkitchen_tsdf"), index).rgb


# --- pure steps -------------------------------------------------------------------------------------

def _anchor(stride: int, gx: int, gy: int, size: int = 416) -> int:
    """Row of grid cell (gx, gy) of ``stride`` in the (N, 85) head output."""
    start = sum((size // s) ** 2 for s in (8, 16, 32) if s < stride)
    return start + gy * (size // stride) + gx


def _fire(raw: np.ndarray, stride: int, gx: int, gy: int, off: tuple[float, float], wh: tuple[float, float],
          obj: float, probs: dict[int, float]) -> None:
    row = raw[0, _anchor(stride, gx, gy)]
    row[0:2] = off
    row[2:4] = np.log(np.asarray(wh) / stride)
    row[4] = obj
    for c, p in probs.items():
        row[5 + c] = p


def synthetic_raw() -> np.ndarray:
    """A (1, 3549, 85) head output (input 416) with known anchors firing; boxes in input pixels:

    - stride 32, cell (9, 6): dining table 0.95×0.9, box (240, 160, 368, 256)
    - stride 16, cell (10, 8): cup 0.9×0.8 (and bottle 0.9×0.3), box (136, 120, 200, 152)
    - stride 8, cell (21, 17): cup 0.75×0.8 = 0.6, box (138, 120, 202, 152): IoU 0.94 with the cup, suppressed
    - stride 8, cell (20, 17): bowl 0.5, box (132, 120, 196, 152): overlaps the cup, another class, kept
    - stride 32, cell (12, 3): person 0.4, box (368, 80, 432, 144): past the image's right edge
    - stride 16, cell (2, 2): cup 0.2, below the threshold
    """
    raw = np.zeros((1, 3549, 85), np.float32)
    _fire(raw, 32, 9, 6, (0.5, 0.5), (128, 96), 0.95, {TABLE: 0.9})
    _fire(raw, 16, 10, 8, (0.5, 0.5), (64, 32), 0.9, {CUP: 0.8, BOTTLE: 0.3})
    _fire(raw, 8, 21, 17, (0.25, 0.0), (64, 32), 0.75, {CUP: 0.8})
    _fire(raw, 8, 20, 17, (0.5, 0.0), (64, 32), 1.0, {BOWL: 0.5})
    _fire(raw, 32, 12, 3, (0.5, 0.5), (64, 64), 1.0, {PERSON: 0.4})
    _fire(raw, 16, 2, 2, (0.5, 0.5), (32, 32), 1.0, {CUP: 0.2})
    return raw


def test_decode_yolox_boxes_and_scores():
    raw = synthetic_raw()
    boxes, scores = decode_yolox(raw, 416)
    assert boxes.shape == (3549, 4) and scores.shape == (3549, 80)
    np.testing.assert_allclose(boxes[_anchor(16, 10, 8)], [136, 120, 200, 152], atol=1e-3)
    np.testing.assert_allclose(boxes[_anchor(32, 9, 6)], [240, 160, 368, 256], atol=1e-3)
    np.testing.assert_allclose(boxes[_anchor(8, 21, 17)], [138, 120, 202, 152], atol=1e-3)
    assert scores[_anchor(16, 10, 8), CUP] == pytest.approx(0.72)
    assert scores[_anchor(16, 10, 8), BOTTLE] == pytest.approx(0.27)
    assert scores[_anchor(32, 9, 6), TABLE] == pytest.approx(0.855)
    # a (N, 85) array decodes the same; a wrong N is refused
    boxes2, scores2 = decode_yolox(raw[0], 416)
    np.testing.assert_array_equal(boxes2, boxes)
    np.testing.assert_array_equal(scores2, scores)
    with pytest.raises(ValueError, match="3549"):
        decode_yolox(raw[:, :3000], 416)


def test_postprocess_nms_and_original_pixels():
    r = 416 / 640  # a 640x480 frame
    det = postprocess(synthetic_raw(), r, (480, 640, 3), 416, score_threshold=0.3, nms_iou=0.45)
    assert isinstance(det, Detections)
    assert det.names() == ["dining table", "cup", "bowl", "person"]
    np.testing.assert_allclose(det.scores, [0.855, 0.72, 0.5, 0.4], atol=1e-5)
    expected = np.array([
        [240, 160, 368, 256],
        [136, 120, 200, 152],
        [132, 120, 196, 152],
        [368, 80, 432, 144],
    ], np.float64) / r
    expected[3, 2] = 640.0  # clipped to the image
    np.testing.assert_allclose(det.boxes_xyxy, expected, atol=1e-2)
    assert det.boxes_xyxy.dtype == np.float32 and det.class_ids.dtype == np.int32 and det.scores.dtype == np.float32
    # nothing above the threshold: empty detections
    none = postprocess(synthetic_raw(), r, (480, 640, 3), 416, score_threshold=0.9, nms_iou=0.45)
    assert len(none) == 0 and none.boxes_xyxy.shape == (0, 4)


def test_nms_class_aware_and_fallback_agree(monkeypatch):
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [0, 0, 10, 10], [20, 20, 30, 30]], np.float32)
    class_ids = np.array([0, 0, 1, 0])
    scores = np.array([0.5, 0.9, 0.7, 0.3], np.float32)
    assert nms(boxes, class_ids, scores, 0.45).tolist() == [1, 2, 3]
    assert sorted(_nms_numpy(boxes, class_ids, scores, 0.45).tolist()) == [1, 2, 3]
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 300, (400, 2))
    many = np.concatenate([xy, xy + rng.uniform(10, 80, (400, 2))], axis=1).astype(np.float32)
    cls = rng.integers(0, 3, 400)
    sc = rng.uniform(0.3, 1.0, 400).astype(np.float32)
    with_cv2 = nms(many, cls, sc, 0.45)
    monkeypatch.delattr(cv2.dnn, "NMSBoxesBatched", raising=False)
    fallback = nms(many, cls, sc, 0.45)
    assert 10 < len(with_cv2) < 400
    assert with_cv2.tolist() == fallback.tolist()


def test_letterbox_shape_pad_and_ratio():
    wide = np.zeros((100, 200, 3), np.uint8)
    wide[:] = (10, 20, 30)
    blob, r = letterbox(wide, 416)
    assert blob.shape == (1, 3, 416, 416) and blob.dtype == np.float32
    assert r == pytest.approx(2.08)
    assert (blob[0, :, 208:, :] == 114).all()  # padded below
    np.testing.assert_array_equal(blob[0, :, :208, :].reshape(3, -1).mean(axis=1), [10, 20, 30])  # BGR as given
    tall = np.full((480, 240, 3), 7, np.uint8)
    blob, r = letterbox(tall, 416)
    assert r == pytest.approx(416 / 480)
    assert (blob[0, :, :, 208:] == 114).all() and (blob[0, :, :, :208] == 7).all()  # top-left, padded right


# --- the real model on real frames ------------------------------------------------------------------

def test_real_model_frame0_cup_and_dining_table(detector):
    rgb = frame_rgb(0)
    det = detector.detect(rgb)
    names = det.names()
    assert "cup" in names and "dining table" in names, names
    assert isinstance(detector, Detector) and detector.name == "yolox" and detector.classes == COCO_CLASSES
    assert (np.diff(det.scores) <= 0).all() and (det.scores >= 0.3).all()
    h, w = rgb.shape[:2]
    b = det.boxes_xyxy
    assert (b[:, 0] >= 0).all() and (b[:, 2] <= w).all() and (b[:, 1] >= 0).all() and (b[:, 3] <= h).all()
    assert (b[:, 2] > b[:, 0]).all() and (b[:, 3] > b[:, 1]).all()
    # MANIFEST: dining table 0.84, chair 0.74, cup 0.67, chair 0.53
    assert det.scores[names.index("dining table")] == pytest.approx(0.84, abs=0.04)
    assert det.scores[names.index("cup")] == pytest.approx(0.67, abs=0.05)
    # the channel order matters: the same frame fed as BGR loses confidence in the cup or the table
    swapped = detector.detect(np.ascontiguousarray(rgb[:, :, ::-1]))
    assert len(swapped) != len(det) or not np.allclose(swapped.scores, det.scores, atol=1e-3)


def test_real_model_other_frames(detector):
    for index, must in ((300, {"cup", "chair", "tv"}), (900, {"tv", "chair", "cup"})):
        names = set(detector.detect(frame_rgb(index)).names())
        assert must <= names, (index, names)


# --- loading errors ---------------------------------------------------------------------------------

def _truncated_bytes(kind: str) -> bytes:
    if kind == "head":
        return model_file().read_bytes()[:100_000]
    return np.random.default_rng(1).bytes(100_000)


@pytest.mark.parametrize("kind", ["head", "random"])
def test_truncated_explicit_file_is_model_file_error(tmp_path, kind):
    bad = tmp_path / "broken.onnx"
    bad.write_bytes(_truncated_bytes(kind))
    with pytest.raises(ModelFileError) as info:
        YoloxDetector.from_config(DetectorConfig(model_path=str(bad)))
    assert not isinstance(info.value, ModelMissingError)
    msg = str(info.value)
    assert "\n" not in msg and str(bad) in msg
    assert "100,000 of 3,713,911 bytes" in msg
    assert "OpenCV" not in msg and ".cpp" not in msg


@pytest.mark.parametrize("kind", ["head", "random"])
def test_truncated_looked_up_file_is_model_missing(tmp_path, monkeypatch, kind):
    folder = tmp_path / "models"
    folder.mkdir()
    (folder / "yolox_nano.onnx").write_bytes(_truncated_bytes(kind))
    monkeypatch.setenv("DAAAM_MODEL_DIR", str(folder))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with pytest.raises(ModelMissingError) as info:
        make_detector(DetectorConfig())
    msg = str(info.value)
    assert "\n" not in msg and str(folder / "yolox_nano.onnx") in msg
    assert msg.endswith("fetch it again with: daaam models fetch yolox-nano")


def test_absent_file_by_lookup_is_model_missing(tmp_path, monkeypatch):
    (tmp_path / "models").mkdir()
    (tmp_path / "cache").mkdir()
    monkeypatch.setenv("DAAAM_MODEL_DIR", str(tmp_path / "models"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with pytest.raises(ModelMissingError, match="daaam models fetch yolox-nano"):
        make_detector(DetectorConfig())


def test_explicit_missing_file_is_model_file_error(tmp_path):
    with pytest.raises(ModelFileError) as info:
        make_detector(DetectorConfig(model_path=str(tmp_path / "nope.onnx")))
    assert not isinstance(info.value, ModelMissingError) and "nope.onnx" in str(info.value)


def test_wrong_output_shape_is_model_file_error(tmp_path, monkeypatch):
    class WrongNet:
        def setInput(self, blob):  # noqa: N802 - cv2's name
            self.blob = blob

        def forward(self):
            return np.zeros((1, 1000), np.float32)

    other = tmp_path / "classifier.onnx"
    other.write_bytes(b"not used")
    monkeypatch.setattr(cv2.dnn, "readNetFromONNX", lambda path: WrongNet())
    with pytest.raises(ModelFileError) as info:
        YoloxDetector(other)
    msg = str(info.value)
    assert "\n" not in msg and str(other) in msg
    assert "expected output (1, 3549, 85), found (1, 1000)" in msg


# --- the registry -----------------------------------------------------------------------------------

def test_make_detector_default_and_none(monkeypatch, tmp_path):
    monkeypatch.setenv("DAAAM_MODEL_DIR", str(model_file().parent))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    det = make_detector(DetectorConfig())
    assert isinstance(det, YoloxDetector) and isinstance(det, Detector)
    assert det.path == MODEL and det.input_size == 416
    found = det.detect(frame_rgb(0))
    assert "dining table" in found.names()
    assert make_detector(DetectorConfig(backend="none")) is None
