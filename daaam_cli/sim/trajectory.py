"""The robot's tour and the walking person's paths (numpy/scipy only).

The robot is a differential-drive base: it turns on the spot, then drives straight, each
motion with a smoothstep velocity profile (zero speed at both ends, so position and yaw are
continuous with continuous velocity). Paths are shortest paths on the free-space grid
inflated by the robot radius, shortened by line-of-sight, so they never cross walls or
floor-standing furniture.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from daaam_cli.sim.scene import FreeGrid, Room, Scene


def wrap_angle(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def smoothstep(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclass
class Segment:
    """One motion: ``kind`` "drive" (xy0 → xy1 at fixed yaw) or "turn" (yaw0 → yaw1 on the spot)."""

    kind: str
    t0: float
    t1: float
    xy0: tuple[float, float]
    xy1: tuple[float, float]
    yaw0: float
    yaw1: float

    def pose(self, t_s: float) -> tuple[float, float, float]:
        u = smoothstep((t_s - self.t0) / (self.t1 - self.t0)) if self.t1 > self.t0 else 1.0
        if self.kind == "drive":
            x = self.xy0[0] + u * (self.xy1[0] - self.xy0[0])
            y = self.xy0[1] + u * (self.xy1[1] - self.xy0[1])
            return x, y, self.yaw0
        return self.xy0[0], self.xy0[1], wrap_angle(self.yaw0 + u * (self.yaw1 - self.yaw0))


@dataclass
class Tour:
    segments: list[Segment]
    visits: list[tuple[int, float, float]]  # (room index, arrival time, departure time) of planned visits

    @property
    def end_s(self) -> float:
        return self.segments[-1].t1 if self.segments else 0.0

    def pose(self, t_s: float) -> tuple[float, float, float]:
        """(x, y, yaw) of the base at ``t_s``; holds the last pose after the end."""
        starts = [s.t0 for s in self.segments]
        i = max(0, bisect.bisect_right(starts, t_s) - 1)
        return self.segments[i].pose(t_s)

    def segment_at(self, t_s: float) -> Segment:
        starts = [s.t0 for s in self.segments]
        return self.segments[max(0, bisect.bisect_right(starts, t_s) - 1)]


class Planner:
    """Shortest paths on a free-space grid, keeping ``radius`` metres from obstacles."""

    def __init__(self, grid: FreeGrid, radius: float):
        from scipy.sparse import coo_matrix

        self.grid = grid
        self.radius = radius
        self.clear = grid.clearance()
        self.free = self.clear > radius
        ny, nx = self.free.shape
        idx = np.arange(ny * nx).reshape(ny, nx)
        rows, cols, weights = [], [], []
        # cost grows near obstacles, so that paths keep to the middle of free space
        penalty = 1.0 + 0.6 / np.maximum(self.clear - radius + 0.05, 0.05)
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = self.free[max(0, -dy):ny - max(0, dy), max(0, -dx):nx - max(0, dx)]
            ys0, ys1 = max(0, -dy), ny - max(0, dy)
            xs0, xs1 = max(0, -dx), nx - max(0, dx)
            b = self.free[ys0 + dy:ys1 + dy, xs0 + dx:xs1 + dx]
            both = a & b
            src = idx[ys0:ys1, xs0:xs1][both]
            dst = idx[ys0 + dy:ys1 + dy, xs0 + dx:xs1 + dx][both]
            w = math.hypot(dx, dy) * grid.res * 0.5 * (penalty.ravel()[src] + penalty.ravel()[dst])
            rows += [src, dst]
            cols += [dst, src]
            weights += [w, w]
        self.graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(ny * nx, ny * nx)).tocsr()
        self._cache: dict[int, np.ndarray] = {}

    def nearest_free(self, x: float, y: float) -> tuple[int, int]:
        iy, ix = self.grid.cell(x, y)
        ny, nx = self.free.shape
        iy, ix = min(max(iy, 0), ny - 1), min(max(ix, 0), nx - 1)
        if self.free[iy, ix]:
            return iy, ix
        ys, xs = np.nonzero(self.free)
        k = int(np.argmin((ys - iy) ** 2 + (xs - ix) ** 2))
        return int(ys[k]), int(xs[k])

    def line_free(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (self.grid.res * 0.5)) + 1)
        for u in np.linspace(0.0, 1.0, n):
            iy, ix = self.grid.cell(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]))
            if not (0 <= iy < self.free.shape[0] and 0 <= ix < self.free.shape[1]) or not self.free[iy, ix]:
                return False
        return True

    def path(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> list[tuple[float, float]]:
        """Waypoints from ``start_xy`` to ``goal_xy`` (both snapped to free cells), line-of-sight shortened."""
        from scipy.sparse.csgraph import dijkstra

        nx = self.free.shape[1]
        s = self.nearest_free(*start_xy)
        g = self.nearest_free(*goal_xy)
        si, gi = s[0] * nx + s[1], g[0] * nx + g[1]
        if si not in self._cache:
            _, pred = dijkstra(self.graph, indices=si, return_predecessors=True)
            self._cache = {si: pred}
        pred = self._cache[si]
        cells = [gi]
        while cells[-1] != si:
            p = int(pred[cells[-1]])
            if p < 0:
                raise RuntimeError("no free path between two points of the scene")
            cells.append(p)
        cells.reverse()
        pts = [self.grid.center(c // nx, c % nx) for c in cells]
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:
            j = len(pts) - 1
            while j > i + 1 and not self.line_free(pts[i], pts[j]):
                j -= 1
            out.append(pts[j])
            i = j
        return out


def room_viewpoint(planner: Planner, room: Room) -> tuple[float, float]:
    """The free spot of ``room`` with the most clearance, preferring the room centre."""
    grid = planner.grid
    iy0, ix0 = grid.cell(room.xmin, room.ymin)
    iy1, ix1 = grid.cell(room.xmax, room.ymax)
    clear = planner.clear[iy0:iy1, ix0:ix1]
    ys, xs = np.mgrid[iy0:iy1, ix0:ix1]
    cx, cy = room.center_xy
    px = grid.origin_xy[0] + (xs + 0.5) * grid.res
    py = grid.origin_xy[1] + (ys + 0.5) * grid.res
    score = np.minimum(clear, 1.2) - 0.25 * np.hypot(px - cx, py - cy)
    score[~planner.free[iy0:iy1, ix0:ix1]] = -np.inf
    k = int(np.argmax(score))
    return float(px.ravel()[k]), float(py.ravel()[k])


def random_room_spot(planner: Planner, room: Room, rng: np.random.Generator, far_from: tuple[float, float],
                     min_dist: float = 1.0) -> tuple[float, float] | None:
    grid = planner.grid
    iy0, ix0 = grid.cell(room.xmin, room.ymin)
    iy1, ix1 = grid.cell(room.xmax, room.ymax)
    ok = planner.clear[iy0:iy1, ix0:ix1] > planner.radius + 0.1
    ys, xs = np.nonzero(ok)
    if len(ys) == 0:
        return None
    px = grid.origin_xy[0] + (xs + ix0 + 0.5) * grid.res
    py = grid.origin_xy[1] + (ys + iy0 + 0.5) * grid.res
    far = np.hypot(px - far_from[0], py - far_from[1]) >= min_dist
    if far.any():
        px, py = px[far], py[far]
    k = int(rng.integers(len(px)))
    return float(px[k]), float(py[k])


class _TourBuilder:
    def __init__(self, speed: float, turn_rate: float, xy: tuple[float, float], yaw: float):
        self.speed = speed
        self.turn_rate = turn_rate
        self.t = 0.0
        self.xy = xy
        self.yaw = yaw
        self.segments: list[Segment] = []

    def turn_to(self, yaw: float) -> None:
        delta = wrap_angle(yaw - self.yaw)
        self.turn_by(delta)

    def turn_by(self, delta: float) -> None:
        if abs(delta) < 1e-6:
            return
        dt = abs(delta) / self.turn_rate
        self.segments.append(Segment("turn", self.t, self.t + dt, self.xy, self.xy, self.yaw, self.yaw + delta))
        self.t += dt
        self.yaw = wrap_angle(self.yaw + delta)

    def drive_to(self, xy: tuple[float, float]) -> None:
        dist = math.hypot(xy[0] - self.xy[0], xy[1] - self.xy[1])
        if dist < 1e-6:
            return
        self.turn_to(math.atan2(xy[1] - self.xy[1], xy[0] - self.xy[0]))
        dt = dist / self.speed
        self.segments.append(Segment("drive", self.t, self.t + dt, self.xy, xy, self.yaw, self.yaw))
        self.t += dt
        self.xy = xy

    def follow(self, path: list[tuple[float, float]]) -> None:
        for p in path[1:]:
            self.drive_to(p)


def first_round(scene: Scene) -> list[int]:
    """Every room once from room 0, stepping through doors where possible (2x2 grid: around the loop)."""
    adjacent: dict[int, set[int]] = {i: set() for i in range(len(scene.rooms))}
    for d in scene.doors:
        adjacent[d.rooms[0]].add(d.rooms[1])
        adjacent[d.rooms[1]].add(d.rooms[0])
    order = [0]
    while len(order) < len(scene.rooms):
        here = order[-1]
        nxt = sorted(adjacent[here] - set(order))
        if not nxt:  # dead end: the nearest room not yet visited
            cx, cy = scene.rooms[here].center_xy
            rest = [i for i in range(len(scene.rooms)) if i not in order]
            nxt = sorted(rest, key=lambda i: (math.hypot(scene.rooms[i].center_xy[0] - cx,
                                                         scene.rooms[i].center_xy[1] - cy), i))
        order.append(nxt[0])
    return order


def plan_tour(scene: Scene, planner: Planner, duration_s: float, speed: float, turn_rate_rad: float,
              spin_rad: float, rng: np.random.Generator) -> Tour:
    """Start in the first room, visit every room in order, come back to the first, then random rooms.

    Each visit drives to a random spot of the room, then to its viewpoint, and turns on the spot by
    ``spin_rad`` (alternating direction) to look around. Stops once ``duration_s`` is covered.
    """
    n = len(scene.rooms)
    views = [room_viewpoint(planner, r) for r in scene.rooms]
    order = first_round(scene) + [0]
    tb = _TourBuilder(speed, turn_rate_rad, views[0], float(rng.uniform(-math.pi, math.pi)))
    visits: list[tuple[int, float, float]] = []
    spin_sign = 1.0
    first = True
    k = 0
    while tb.t < duration_s:
        if k < len(order):
            room_i = order[k]
        else:
            choices = [i for i in range(n) if i != visits[-1][0]] or [0]
            room_i = choices[int(rng.integers(len(choices)))]
        k += 1
        room = scene.rooms[room_i]
        arrive = tb.t
        if not first:
            spot = random_room_spot(planner, room, rng, views[room_i])
            if spot is not None:
                tb.follow(planner.path(tb.xy, spot))
            tb.follow(planner.path(tb.xy, views[room_i]))
        first = False
        tb.turn_by(spin_sign * spin_rad)
        spin_sign = -spin_sign
        visits.append((room_i, arrive, tb.t))
    return Tour(tb.segments, visits)


@dataclass
class Walk:
    """A person walking the polyline ``points_xy`` at ``speed`` starting at ``t0``."""

    points_xy: list[tuple[float, float]]
    t0: float
    speed: float

    @property
    def length(self) -> float:
        return float(sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(self.points_xy, self.points_xy[1:], strict=False)))

    @property
    def t1(self) -> float:
        return self.t0 + self.length / self.speed

    def pose(self, t_s: float) -> tuple[float, float, float, float] | None:
        """(x, y, heading, distance walked) at ``t_s``, or None outside the walk."""
        if t_s < self.t0 or t_s > self.t1:
            return None
        d = (t_s - self.t0) * self.speed
        walked = d
        for a, b in zip(self.points_xy, self.points_xy[1:], strict=False):
            seg = math.hypot(b[0] - a[0], b[1] - a[1])
            if d <= seg or b == self.points_xy[-1]:
                u = min(d / seg, 1.0) if seg > 0 else 1.0
                return a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), math.atan2(b[1] - a[1], b[0] - a[0]), walked
            d -= seg
        return None


def plan_person_walks(scene: Scene, tour: Tour, person_planner: Planner, count: int, speed: float,
                      rng: np.random.Generator) -> list[Walk]:
    """Walks that cross in front of the robot: each passes a point ahead of the camera mid-way.

    Candidate moments are the robot's longer drives (their middle first), then its turns on the
    spot; the crossing point lies 1.5-3 m ahead in the robot's room, and the walk runs
    perpendicular to the view, up to 2.5 m to each side, clear of walls and furniture.
    """
    drives = sorted((s for s in tour.segments if s.kind == "drive" and s.t1 - s.t0 > 1.0), key=lambda s: -(s.t1 - s.t0))
    turns = sorted((s for s in tour.segments if s.kind == "turn" and s.t1 - s.t0 > 0.5), key=lambda s: -(s.t1 - s.t0))
    moments = [s.t0 + f * (s.t1 - s.t0) for s in drives for f in (0.5, 0.3, 0.7)]
    moments += [s.t0 + f * (s.t1 - s.t0) for s in turns for f in (0.5, 0.25, 0.75)]
    walks: list[Walk] = []
    for t_mid in moments:
        if len(walks) >= count:
            break
        if any(w.t0 - 2.0 <= t_mid <= w.t1 + 2.0 for w in walks):
            continue
        walk = _crossing(scene, tour, person_planner, t_mid, speed, rng)
        if walk is not None:
            walks.append(walk)
    walks.sort(key=lambda w: w.t0)
    return walks


def _crossing(scene: Scene, tour: Tour, planner: Planner, t_mid: float, speed: float,
              rng: np.random.Generator) -> Walk | None:
    x, y, yaw = tour.pose(t_mid)
    room = scene.room_at(x, y)
    if room is None:
        return None
    heading = (math.cos(yaw), math.sin(yaw))
    perp = (-heading[1], heading[0])
    for ahead in (2.5, 2.0, 3.0, 1.5):
        p = (x + heading[0] * ahead, y + heading[1] * ahead)
        if scene.room_at(*p) is not room:
            continue
        iy, ix = planner.grid.cell(*p)
        if not planner.free[iy, ix]:
            continue
        ends = []
        for sgn in (-1.0, 1.0):
            best = None
            for reach in (2.5, 2.0, 1.5, 1.0):
                q = (p[0] + sgn * perp[0] * reach, p[1] + sgn * perp[1] * reach)
                if planner.line_free(p, q):
                    best = q
                    break
            ends.append(best)
        if ends[0] is None or ends[1] is None:
            continue
        a, b = (ends[0], ends[1]) if rng.random() < 0.5 else (ends[1], ends[0])
        walk = Walk([a, p, b], t_mid - math.hypot(p[0] - a[0], p[1] - a[1]) / speed, speed)
        if walk.t0 >= 0.0 and walk.t1 <= tour.end_s:
            return walk
    return None
