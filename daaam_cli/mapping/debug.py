"""Debug pictures: fragments and track ids drawn over the colour image; the traversability field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.atomic import atomic_path, write_bytes_atomic


def _color(track_id: int) -> tuple[int, int, int]:
    rng = np.random.default_rng(track_id * 7919 + 17)
    return tuple(int(c) for c in rng.integers(60, 256, 3))  # type: ignore[return-value]


def write_overlay(path: Path, frame: Any, tracked: list[Any]) -> None:
    import cv2

    img = frame.rgb.copy()
    overlay = img.copy()
    for ts in tracked:
        overlay[ts.segment.mask] = _color(ts.track_id)
    img = cv2.addWeighted(overlay, 0.5, img, 0.5, 0)
    for ts in tracked:
        x0, y0, x1, y1 = (int(v) for v in ts.segment.box_xyxy)
        color = _color(ts.track_id)
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), color, 1)
        cv2.putText(img, f"#{ts.track_id}", (x0 + 2, max(y0 + 12, 12)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 2, cv2.LINE_AA)
        cv2.putText(img, f"#{ts.track_id}", (x0 + 2, max(y0 + 12, 12)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    color, 1, cv2.LINE_AA)
    cv2.putText(img, f"frame {frame.index}: {len(tracked)} tracked segments", (6, img.shape[0] - 8),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        tmp.write_bytes(buf.tobytes())


# BGR colours of the traversability picture (docs/artifacts.md "map/traversability.png")
_UNKNOWN, _BLOCKED, _OBSTACLE, _PATH = (60, 60, 60), (60, 60, 140), (0, 0, 200), (0, 165, 255)
_TRAVERSABLE, _FROM_PATH, _FROM_FREE = (0, 200, 0), (0, 200, 200), (200, 200, 0)


def render_traversability(places: Any, camera_positions_xyz: np.ndarray | None = None, scale: int = 8) -> np.ndarray:
    """Top-down BGR picture of ``places.grid`` (a :class:`~daaam_cli.mapping.places.PlacesResult`)
    with the rectangles, their edges and the camera path; ``scale`` pixels per cell."""
    import cv2

    from daaam_cli.mapping.places import NON_TRAVERSABLE

    g = places.grid
    img = np.empty(g.shape + (3,), np.uint8)
    img[:] = _UNKNOWN
    img[g.label == NON_TRAVERSABLE] = _BLOCKED
    img[g.obstacle_count > 0] = _OBSTACLE
    img[g.traversable] = _TRAVERSABLE
    img[g.traversable & g.floor_from_trajectory] = _FROM_PATH
    if g.floor_from_free_space is not None:
        img[g.traversable & g.floor_from_free_space] = _FROM_FREE
    s = max(1, int(scale))
    img = np.ascontiguousarray(np.repeat(np.repeat(img, s, axis=0), s, axis=1))

    def centre(p: Any) -> tuple[int, int]:
        i0, j0, i1, j1 = p.cell_box
        return int((j0 + j1 + 1) * s / 2), int((i0 + i1 + 1) * s / 2)

    for p in places.places:
        i0, j0, i1, j1 = p.cell_box
        cv2.rectangle(img, (j0 * s, i0 * s), ((j1 + 1) * s - 1, (i1 + 1) * s - 1), (255, 255, 255), 1)
    by_id = {p.place_id: p for p in places.places}
    for e in places.edges:
        color = (255, 0, 0) if e.via == "side" else (255, 0, 255)
        cv2.line(img, centre(by_id[e.place_a]), centre(by_id[e.place_b]), color, max(1, s // 4))
    if camera_positions_xyz is not None and len(camera_positions_xyz):
        ab, _ = g.world_to_ab(camera_positions_xyz)
        ij = ((ab - g.origin_ab) / g.cell_size_m * s).astype(int)
        for i, j in ij[:: max(1, len(ij) // 300)]:
            cv2.circle(img, (int(j), int(i)), max(1, s // 4), _PATH, -1)
    return img


def write_traversability(png_path: Path, npz_path: Path, places: Any,
                         camera_positions_xyz: np.ndarray | None = None) -> None:
    """``map/traversability.png`` and ``.npz`` (see docs/artifacts.md); nothing without a grid."""
    import io

    import cv2

    g = places.grid
    if g is None:
        return
    ok, png = cv2.imencode(".png", render_traversability(places, camera_positions_xyz))
    if not ok:
        raise RuntimeError("could not encode the traversability picture")
    write_bytes_atomic(png_path, png.tobytes())
    buf = io.BytesIO()
    np.savez_compressed(
        buf, label=g.label, floor=g.floor, traversable=g.traversable, floor_from_trajectory=g.floor_from_trajectory,
        floor_from_free_space=(g.floor_from_free_space if g.floor_from_free_space is not None
                               else np.zeros(g.shape, bool)),
        floor_count=g.floor_count, obstacle_count=g.obstacle_count, origin_ab=g.origin_ab,
        axis_a_world=g.axis_a_world, axis_b_world=g.axis_b_world, up_world=g.up_world,
        cell_size_m=np.float64(g.cell_size_m), floor_height_m=np.float64(g.floor_height_m))
    write_bytes_atomic(npz_path, buf.getvalue())
