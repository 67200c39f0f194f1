"""Schemas of the map stage's tables (documented in ``docs/artifacts.md``).

``map/observations.parquet`` (``daaam.map.observations``): one row per tracked segment per
frame; the mask is stored as a PNG of the mask cropped to ``mask_box`` (x0, y0, x1, y1,
exclusive). ``map/fragments.parquet`` (``daaam.map.fragments``): one row per fragment
(track with ≥ ``min_obs_per_track`` observations). ``map/places.parquet`` and
``map/place_edges.parquet``: traversability places. ``map/trajectory.parquet``: the agent.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from daaam_cli.errors import ArtifactError

OBS_FORMAT, FRAG_FORMAT, PLACES_FORMAT, EDGES_FORMAT, TRAJ_FORMAT = (
    "daaam.map.observations", "daaam.map.fragments", "daaam.map.places", "daaam.map.place_edges",
    "daaam.map.trajectory")
CLASS_VOTES_FORMAT, BOX_GROUPS_FORMAT = "daaam.map.class_votes", "daaam.map.box_groups"
SCHEMA_VERSION = "1.5"  # 1.1: place_edges via / length_m; 1.2: class_votes, box_groups; 1.3: absent_since_ns;
# 1.4: sighting_stamps_ns; 1.5: depthless
MAJOR = 1


def observations_schema() -> Any:
    import pyarrow as pa

    return pa.schema([
        ("frame_index", pa.int32()), ("stamp_ns", pa.int64()), ("track_id", pa.int32()),
        ("fragment_id", pa.int32()), ("box_xyxy", pa.list_(pa.float32(), 4)), ("area_px", pa.int32()),
        ("score", pa.float32()), ("centroid_xyz", pa.list_(pa.float64(), 3)),
        ("mask_box", pa.list_(pa.int32(), 4)), ("mask_png", pa.binary()), ("gt_id", pa.int32()),
    ])


def fragments_schema() -> Any:
    import pyarrow as pa

    return pa.schema([
        ("fragment_id", pa.int32()), ("track_id", pa.int32()), ("num_obs", pa.int32()),
        ("first_frame_index", pa.int32()), ("last_frame_index", pa.int32()),
        ("first_stamp_ns", pa.int64()), ("last_stamp_ns", pa.int64()),
        ("centroid_xyz", pa.list_(pa.float64(), 3)), ("bbox_min_xyz", pa.list_(pa.float64(), 3)),
        ("bbox_max_xyz", pa.list_(pa.float64(), 3)), ("extent_xyz", pa.list_(pa.float64(), 3)),
        ("dynamic", pa.bool_()), ("displacement_m", pa.float64()),
        ("trajectory_stamp_ns", pa.list_(pa.int64())), ("trajectory_xyz", pa.list_(pa.float64())),
        ("num_points", pa.int32()), ("points_xyz_f32", pa.binary()), ("points_rgb_u8", pa.binary()),
        ("gt_id", pa.int32()), ("absent_since_ns", pa.int64()), ("sighting_stamps_ns", pa.list_(pa.int64())),
        ("depthless", pa.bool_()),
    ])


def places_schema() -> Any:
    import pyarrow as pa

    return pa.schema([
        ("place_id", pa.int32()), ("centre_xyz", pa.list_(pa.float64(), 3)),
        ("floor_xyz", pa.list_(pa.float64(), 3)), ("corners_xyz", pa.list_(pa.float64(), 12)),
        ("size_m", pa.list_(pa.float64(), 2)), ("side_labels", pa.list_(pa.string(), 4)),
        ("first_seen_ns", pa.int64()), ("last_seen_ns", pa.int64()), ("num_frames_seen", pa.int32()),
    ])


def edges_schema() -> Any:
    import pyarrow as pa

    return pa.schema([("place_a", pa.int32()), ("place_b", pa.int32()), ("overlap_m", pa.float64()),
                      ("via", pa.string()), ("length_m", pa.float64())])


def trajectory_schema() -> Any:
    import pyarrow as pa

    return pa.schema([("frame_index", pa.int32()), ("stamp_ns", pa.int64()),
                      ("T_world_cam", pa.list_(pa.float64(), 16))])


def encode_mask(mask: np.ndarray, box_xyxy: np.ndarray) -> tuple[list[int], bytes]:
    """Crop a (H, W) bool mask to its box and PNG-encode it (1 byte per pixel, 0/255)."""
    import cv2

    h, w = mask.shape
    x0, y0, x1, y1 = (int(v) for v in np.round(box_xyxy))
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(w, max(x1, x0 + 1)), min(h, max(y1, y0 + 1))
    crop = (mask[y0:y1, x0:x1].astype(np.uint8) * 255)
    ok, buf = cv2.imencode(".png", crop, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise ArtifactError("could not encode a mask as PNG")
    return [x0, y0, x1, y1], buf.tobytes()


def decode_mask(mask_box: list[int], data: bytes, height: int, width: int) -> np.ndarray:
    """The full-size (H, W) bool mask from a cropped PNG."""
    import cv2

    crop = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if crop is None:
        raise ArtifactError("could not decode an observation mask")
    x0, y0, x1, y1 = mask_box
    full = np.zeros((height, width), bool)
    full[y0:y1, x0:x1] = crop[: y1 - y0, : x1 - x0] > 127
    return full
