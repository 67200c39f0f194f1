"""The top-down picture: background footprint, places graph, regions, objects, trajectory.

Labels are the object's class or the short noun phrase its description opens with (never cut
inside a phrase). They are placed greedily, the most observed objects first: each tries spots
around its marker, nearest first, and takes the first that overlaps no label placed before it
(nor a region's name) and stays inside the picture; a label set away from its marker gets a
leader line. A label with no free spot is left out: fewer labels rather than unreadable ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.atomic import atomic_path
from daaam_cli.core.geometry import horizontal_basis
from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.export.labels import short_label

# offsets tried around a marker, in display pixels: rings of 8 directions, nearest ring first
_RINGS_PX = (5.0, 16.0, 30.0, 46.0, 64.0)
_DIRECTIONS = [(1, 1), (1, -1), (-1, 1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1)]


Box = tuple[float, float, float, float]  # x0, y0, x1, y1 in display pixels


@dataclass
class PlacedLabel:
    text: str
    anchor_px: tuple[float, float]
    box_px: Box
    leader: bool


def _overlaps(a: Box, b: Box, pad: float = 1.0) -> bool:
    return a[0] < b[2] + pad and b[0] < a[2] + pad and a[1] < b[3] + pad and b[1] < a[3] + pad


def place_labels(ax: Any, items: list[tuple[np.ndarray, str]], taken: list[Box],
                 fontsize: float = 6.5) -> list[PlacedLabel]:
    """Put each (data xy, text) where it overlaps nothing placed yet; those with no room are left out."""
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    frame = fig.bbox  # labels may leave the axes (the saved picture grows to hold them), not the figure
    bounds = (frame.x0 + 2, frame.y0 + 2, frame.x1 - 2, frame.y1 - 2)
    placed: list[PlacedLabel] = []
    anchors = ax.transData.transform(np.asarray([xy for xy, _ in items], np.float64).reshape(-1, 2))
    # obstacles: what is taken already, the labels placed so far, every labelled marker but a label's
    # own, and the leader lines drawn so far (sampled points along each)
    boxes = list(taken)
    markers = [(x - 3, y - 3, x + 3, y + 3) for x, y in anchors]
    leaders: list[np.ndarray] = []
    for k, ((xy, text), ax_px) in enumerate(zip(items, anchors, strict=True)):
        probe = ax.text(0, 0, text, fontsize=fontsize)
        ext = probe.get_window_extent(renderer)
        probe.remove()
        obstacles = boxes + markers[:k] + markers[k + 1:]
        spot, line = _free_spot(ax_px, ext.width + 2, ext.height + 2, bounds, obstacles, leaders)
        if spot is None:
            continue
        boxes.append(spot)
        placed.append(PlacedLabel(text, (float(ax_px[0]), float(ax_px[1])), spot, line is not None))
        if line is not None:
            leaders.append(line)
        # draw at the box's lower-left corner, in data coordinates
        corner = ax.transData.inverted().transform([[spot[0] + 1, spot[1] + 1]])[0]
        ax.text(corner[0], corner[1], text, fontsize=fontsize, ha="left", va="bottom", zorder=6,
                bbox={"facecolor": "white", "alpha": 0.75, "lw": 0, "pad": 0.5})
        if line is not None:
            end = ax.transData.inverted().transform([_nearest_point(spot, ax_px)])[0]
            ax.plot([xy[0], end[0]], [xy[1], end[1]], color="0.35", lw=0.5, zorder=5)
    return placed


def _free_spot(p: np.ndarray, w: float, h: float, bounds: Box, obstacles: list[Box],
               leaders: list[np.ndarray]) -> tuple[Box | None, np.ndarray | None]:
    """The nearest spot around ``p`` for a w × h label that stays in ``bounds``, overlaps no obstacle
    and no leader line, and (away from the marker) whose own leader crosses no obstacle:
    (its box or None, the sampled leader line or None when the label sits at its marker)."""
    for ring in _RINGS_PX:
        for dx, dy in _DIRECTIONS:
            cx, cy = p[0] + dx * ring, p[1] + dy * ring
            x0 = cx if dx > 0 else cx - w if dx < 0 else cx - w / 2
            y0 = cy if dy > 0 else cy - h if dy < 0 else cy - h / 2
            box = (x0, y0, x0 + w, y0 + h)
            if not (box[0] >= bounds[0] and box[1] >= bounds[1] and box[2] <= bounds[2] and box[3] <= bounds[3]):
                continue
            if any(_overlaps(box, b) for b in obstacles) or any(_contains(box, pts) for pts in leaders):
                continue
            line = _samples(p, _nearest_point(box, p)) if ring > _RINGS_PX[0] else None
            if line is not None and any(_contains(b, line) for b in obstacles):
                continue
            return box, line
    return None, None


def _samples(a: np.ndarray, b: tuple[float, float], n: int = 12) -> np.ndarray:
    """Points along a leader line, leaving out its ends (the marker, the label's edge)."""
    t = np.linspace(0.1, 0.9, n)[:, None]
    return np.asarray(a, np.float64) * (1 - t) + np.asarray(b, np.float64) * t


def _contains(box: Box, pts: np.ndarray) -> bool:
    return bool(np.any((pts[:, 0] > box[0]) & (pts[:, 0] < box[2]) & (pts[:, 1] > box[1]) & (pts[:, 1] < box[3])))


def _nearest_point(box: Box, p: np.ndarray) -> tuple[float, float]:
    return float(np.clip(p[0], box[0], box[2])), float(np.clip(p[1], box[1], box[3]))


def write_png(graph: SceneGraph, path: Path, background_xyz: np.ndarray | None = None, dpi: int = 130,
              max_labels: int = 40) -> dict[str, Any]:
    """Top-down picture; returns what it labelled (``labels``: the placed labels, ``skipped``: how
    many of the ``max_labels`` most observed objects found no free spot)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    basis = horizontal_basis(graph.up_world)

    def flat(xyz: Any) -> np.ndarray:
        return np.asarray(xyz, dtype=np.float64).reshape(-1, 3) @ basis.T

    bg = flat(background_xyz) if background_xyz is not None and len(background_xyz) else np.zeros((0, 2))
    extent = np.concatenate([bg, flat([o.position_xyz for o in graph.objects] or np.zeros((0, 3))),
                             flat([p.position_xyz for p in graph.places] or np.zeros((0, 3))),
                             flat([a.position_xyz for a in graph.agent] or np.zeros((0, 3)))])
    span = np.ptp(extent, axis=0) if len(extent) else np.ones(2)
    aspect = float(np.clip(span[1] / max(span[0], 1e-6), 0.45, 1.6))  # the figure follows the scene's shape
    fig, ax = plt.subplots(figsize=(11, 11 * aspect + 0.8), dpi=dpi)
    if len(bg):
        ax.scatter(bg[:, 0], bg[:, 1], s=0.3, color="0.75", alpha=0.5, zorder=0, rasterized=True,
                   label="background surface")
    cmap = plt.get_cmap("tab20")
    region_color = {r.id: cmap(k % 20) for k, r in enumerate(graph.regions)}
    place_xy = {p.id: flat(p.position_xyz)[0] for p in graph.places}
    for a, b in graph.place_edges:
        if a in place_xy and b in place_xy:
            ax.plot(*np.stack([place_xy[a], place_xy[b]]).T, color="0.6", lw=0.8, zorder=1)
    for p in graph.places:
        ax.scatter(*place_xy[p.id], s=18, color=region_color.get(p.region_id, "0.4"), zorder=2)
    if graph.agent:
        traj = flat([a.position_xyz for a in graph.agent])
        ax.plot(traj[:, 0], traj[:, 1], color="tab:red", lw=1.2, alpha=0.8, label="trajectory", zorder=3)
        ax.scatter(*traj[0], marker="o", color="tab:red", s=40, zorder=4)
    # the most observed objects get labels (in that order of priority); the rest are small grey marks
    ranked = sorted(graph.objects, key=lambda o: (-o.num_observations, o.id))[:max_labels]
    labelled = {o.id for o in ranked}
    for o in graph.objects:
        xy = flat(o.position_xyz)[0]
        ax.scatter(*xy, marker="s" if not o.dynamic else "^", s=22 if o.id in labelled else 8,
                   color="black" if o.id in labelled else "0.45", zorder=4)
    ax.set_aspect("equal", adjustable="datalim")  # the axes fill the figure; the limits grow to fit
    ax.set_xlabel("m")
    ax.set_ylabel("m")
    ax.set_title(f"daaam scene graph: {len(graph.objects)} objects, {len(graph.places)} places, "
                 f"{len(graph.regions)} regions (top view; square = object, triangle = dynamic)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right")
    fig.canvas.draw()  # fixes the axes' limits and layout, so display positions are final
    renderer = fig.canvas.get_renderer()
    taken = []
    for r in graph.regions:
        pts = np.array([place_xy[pid] for pid in r.place_ids if pid in place_xy])
        if len(pts):
            c = pts.mean(axis=0)
            t = ax.text(c[0], c[1], r.name or f"region {r.id}", fontsize=11, weight="bold", ha="center",
                        color=region_color[r.id], bbox={"facecolor": "white", "alpha": 0.7, "lw": 0}, zorder=5)
            e = t.get_window_extent(renderer)
            taken.append((e.x0, e.y0, e.x1, e.y1))
    if ax.get_legend() is not None:
        legend = ax.get_legend().get_window_extent(renderer)
        taken.append((legend.x0, legend.y0, legend.x1, legend.y1))
    title = ax.title.get_window_extent(renderer)
    taken.append((title.x0, title.y0, title.x1, title.y1))
    placed = place_labels(ax, [(flat(o.position_xyz)[0], short_label(o)) for o in ranked], taken)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return {"labels": placed, "skipped": len(ranked) - len(placed)}
