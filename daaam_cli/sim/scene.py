"""Procedural indoor scenes: rooms on a grid joined by doors, walls, floors, furniture, small objects.

Pure numpy: arrays and dataclasses in, arrays and dataclasses out. World frame z-up, metres.
Object ids start at 1 (0 is the background: floor, walls, ceiling).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daaam_cli.sim.objects import PALETTE, ObjectModel, build_model
from daaam_cli.sim.primitives import Mesh, box_from_bounds, merge, rot_z

WALL_THICKNESS_M = 0.1
DOOR_HEIGHT_M = 2.05
WALL_RGB = (222, 216, 200)
CEILING_RGB = (245, 245, 240)
GRID_RES_M = 0.05

# furniture: (class, where, variant, min count, max count); where = wall | corner | centre | around
# small: (class, variant, min count, max count), placed on the room's furniture tops
ROOM_TEMPLATES: dict[str, dict] = {
    "kitchen": {
        "floor_rgb": (190, 186, 176),
        "furniture": [("table", "centre", "", 1, 1), ("chair", "around", "", 2, 3), ("cabinet", "wall", "", 2, 2),
                      ("shelf", "wall", "", 0, 1), ("bin", "corner", "", 1, 1), ("plant", "corner", "", 0, 1)],
        "small": [("mug", "", 2, 2), ("bottle", "", 1, 2), ("vase", "", 0, 1), ("box", "small", 0, 1)],
    },
    "office": {
        "floor_rgb": (96, 104, 118),
        "furniture": [("table", "wall", "", 1, 1), ("chair", "around", "", 1, 1), ("shelf", "wall", "", 1, 1),
                      ("cabinet", "wall", "", 1, 1), ("lamp", "corner", "", 1, 1), ("plant", "corner", "", 1, 1),
                      ("bin", "corner", "", 0, 1)],
        "small": [("monitor", "", 1, 1), ("laptop", "", 1, 1), ("mug", "", 1, 1), ("book", "", 1, 2),
                  ("box", "small", 0, 1)],
    },
    "living room": {
        "floor_rgb": (150, 118, 88),
        "furniture": [("sofa", "wall", "", 1, 1), ("table", "centre", "low", 1, 1), ("lamp", "corner", "", 1, 1),
                      ("plant", "corner", "", 1, 2), ("shelf", "wall", "", 1, 1), ("cabinet", "wall", "", 0, 1),
                      ("chair", "wall", "", 0, 1)],
        "small": [("book", "", 1, 2), ("vase", "", 1, 1), ("bottle", "", 0, 1), ("mug", "", 0, 1),
                  ("plant", "small", 0, 1)],
    },
    "bedroom": {
        "floor_rgb": (168, 150, 130),
        "furniture": [("bed", "wall", "", 1, 1), ("cabinet", "wall", "small", 1, 2), ("lamp", "corner", "", 1, 1),
                      ("shelf", "wall", "", 0, 1), ("box", "corner", "", 1, 1), ("plant", "corner", "", 0, 1)],
        "small": [("book", "", 1, 2), ("bottle", "", 0, 1), ("mug", "", 0, 1), ("box", "small", 0, 1)],
    },
    "dining room": {
        "floor_rgb": (176, 160, 140),
        "furniture": [("table", "centre", "", 1, 1), ("chair", "around", "", 3, 4), ("cabinet", "wall", "", 1, 2),
                      ("plant", "corner", "", 1, 1), ("lamp", "corner", "", 0, 1)],
        "small": [("bottle", "", 1, 2), ("vase", "", 1, 1), ("mug", "", 1, 2)],
    },
    "study": {
        "floor_rgb": (110, 112, 104),
        "furniture": [("table", "wall", "", 1, 1), ("chair", "around", "", 1, 2), ("shelf", "wall", "", 1, 2),
                      ("lamp", "corner", "", 1, 1), ("bin", "corner", "", 1, 1)],
        "small": [("laptop", "", 1, 1), ("book", "", 1, 3), ("mug", "", 0, 1), ("monitor", "", 0, 1)],
    },
}
KNOWN_ROOMS = tuple(ROOM_TEMPLATES)
# what may stand on what (default: any furniture with a top)
SUPPORT_PREFERENCE = {"monitor": ("table",), "laptop": ("table",)}


@dataclass
class Room:
    name: str
    xmin: float
    xmax: float
    ymin: float
    ymax: float

    @property
    def polygon_xy(self) -> list[list[float]]:
        """Counter-clockwise corners, at the wall centre lines."""
        return [[self.xmin, self.ymin], [self.xmax, self.ymin], [self.xmax, self.ymax], [self.xmin, self.ymax]]

    @property
    def center_xy(self) -> tuple[float, float]:
        return (0.5 * (self.xmin + self.xmax), 0.5 * (self.ymin + self.ymax))

    def interior(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        m = WALL_THICKNESS_M / 2 + margin
        return (self.xmin + m, self.xmax - m, self.ymin + m, self.ymax - m)

    def contains(self, x: float, y: float) -> bool:
        return self.xmin <= x < self.xmax and self.ymin <= y < self.ymax


@dataclass
class Door:
    center_xy: tuple[float, float]
    wall_axis: str  # "x": the wall runs along x (the door is passed along y); "y": the reverse
    rooms: tuple[int, int]
    width: float


@dataclass
class Placement:
    """Where an object stands from ``start_s`` to ``end_s`` (None: until the end). ``base_xyz``: model origin."""

    base_xyz: tuple[float, float, float]
    yaw: float
    start_s: float
    end_s: float | None
    room: str
    support_id: int | None = None

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s and (self.end_s is None or t_s < self.end_s)


@dataclass
class SceneObject:
    id: int
    cls: str
    color: str
    model: ObjectModel
    placements: list[Placement]
    on_floor: bool

    @property
    def rgb(self) -> tuple[int, int, int]:
        return PALETTE[self.color]

    def world_mesh(self, index: int) -> Mesh:
        p = self.placements[index]
        return self.model.mesh.recoloured(self.rgb).transformed(rot_z(p.yaw), p.base_xyz)

    def bounds(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        return self.world_mesh(index).bounds()

    def footprint(self, index: int) -> tuple[float, float, float, float]:
        """World (xmin, xmax, ymin, ymax) of the model's footprint box."""
        return footprint_rect(self.model, self.placements[index].base_xyz, self.placements[index].yaw)

    def support_world(self, index: int) -> tuple[float, float, float, float, float] | None:
        if self.model.support_rect is None:
            return None
        x0, x1, y0, y1, z = self.model.support_rect
        p = self.placements[index]
        corners = np.array([[x0, y0, 0], [x1, y1, 0]]) @ rot_z(p.yaw).T + np.asarray(p.base_xyz)
        return (float(corners[:, 0].min()), float(corners[:, 0].max()), float(corners[:, 1].min()),
                float(corners[:, 1].max()), float(p.base_xyz[2] + z))


@dataclass
class Scene:
    rooms: list[Room]
    doors: list[Door]
    objects: list[SceneObject]
    background: Mesh
    wall_boxes_xy: list[tuple[float, float, float, float]]  # solid wall footprints (xmin, xmax, ymin, ymax)
    bounds_xy: tuple[float, float, float, float]
    wall_height: float
    free_grid: FreeGrid | None = None

    def room_at(self, x: float, y: float) -> Room | None:
        for room in self.rooms:
            if room.contains(x, y):
                return room
        return None

    def object(self, object_id: int) -> SceneObject:
        return self.objects[object_id - 1]


def footprint_rect(model: ObjectModel, base_xyz: tuple[float, float, float], yaw: float
                   ) -> tuple[float, float, float, float]:
    hx, hy = model.half_xy
    if abs(math.sin(yaw)) > 0.5:  # yaw is a multiple of 90 degrees
        hx, hy = hy, hx
    return (base_xyz[0] - hx, base_xyz[0] + hx, base_xyz[1] - hy, base_xyz[1] + hy)


def _overlap(a: tuple[float, float, float, float], b: tuple[float, float, float, float], gap: float = 0.0) -> bool:
    return a[0] < b[1] + gap and b[0] < a[1] + gap and a[2] < b[3] + gap and b[2] < a[3] + gap


def _inside(a: tuple[float, float, float, float], box: tuple[float, float, float, float]) -> bool:
    return a[0] >= box[0] - 1e-9 and a[1] <= box[1] + 1e-9 and a[2] >= box[2] - 1e-9 and a[3] <= box[3] + 1e-9


# -- the free-space grid ----------------------------------------------------------------------

@dataclass
class FreeGrid:
    """A 2-D occupancy grid of walls and floor-standing objects, with clearance (metres) per cell."""

    origin_xy: tuple[float, float]
    res: float
    occupied: np.ndarray  # (ny, nx) bool

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return (int(math.floor((y - self.origin_xy[1]) / self.res)), int(math.floor((x - self.origin_xy[0]) / self.res)))

    def center(self, iy: int, ix: int) -> tuple[float, float]:
        return (self.origin_xy[0] + (ix + 0.5) * self.res, self.origin_xy[1] + (iy + 0.5) * self.res)

    def mark(self, rect: tuple[float, float, float, float], value: bool = True) -> None:
        iy0, ix0 = self.cell(rect[0], rect[2])
        iy1, ix1 = self.cell(rect[1] - 1e-9, rect[3] - 1e-9)
        self.occupied[max(iy0, 0):iy1 + 1, max(ix0, 0):ix1 + 1] = value

    def clearance(self) -> np.ndarray:
        """Distance from each cell centre to the nearest occupied cell, metres."""
        from scipy.ndimage import distance_transform_edt

        return distance_transform_edt(~self.occupied) * self.res

    def copy(self) -> FreeGrid:
        return FreeGrid(self.origin_xy, self.res, self.occupied.copy())


def _connected_ok(grid: FreeGrid, rooms: list[Room], doors: list[Door], radius: float) -> bool:
    """Every door passable, all rooms reachable, each with a spot to turn on."""
    from scipy.ndimage import label

    clear = grid.clearance()
    free = clear > radius
    labels, _ = label(free, structure=np.ones((3, 3), dtype=bool))
    comp = None
    for door in doors:
        lab = labels[grid.cell(*door.center_xy)]
        if lab == 0 or (comp is not None and lab != comp):
            return False
        comp = lab
    for room in rooms:
        iy0, ix0 = grid.cell(room.xmin, room.ymin)
        iy1, ix1 = grid.cell(room.xmax, room.ymax)
        sub = labels[iy0:iy1, ix0:ix1]
        sub_clear = clear[iy0:iy1, ix0:ix1]
        mask = sub == comp if comp is not None else sub > 0
        if mask.sum() * grid.res ** 2 < 2.0 or not np.any(mask & (sub_clear > radius + 0.15)):
            return False
    return True


# -- layout -----------------------------------------------------------------------------------

def _layout_rooms(names: list[str], size_range: tuple[float, float], rng: np.random.Generator
                  ) -> tuple[list[Room], list[tuple[int, int]], int, int]:
    n = len(names)
    cols = n if n <= 3 else math.ceil(n / 2)
    rows = math.ceil(n / cols)
    widths = [float(rng.uniform(*size_range)) for _ in range(cols)]
    depths = [float(rng.uniform(*size_range)) for _ in range(rows)]
    xs = np.concatenate([[0.0], np.cumsum(widths)])
    ys = np.concatenate([[0.0], np.cumsum(depths)])
    rooms, cells = [], []
    for i, name in enumerate(names):
        r, c = divmod(i, cols)
        rooms.append(Room(name, float(xs[c]), float(xs[c + 1]), float(ys[r]), float(ys[r + 1])))
        cells.append((r, c))
    return rooms, cells, rows, cols


def _walls_and_doors(rooms: list[Room], cells: list[tuple[int, int]], door_width: float, wall_height: float,
                     rng: np.random.Generator) -> tuple[list[Mesh], list[tuple[float, float, float, float]], list[Door]]:
    index = {cell: i for i, cell in enumerate(cells)}
    t = WALL_THICKNESS_M
    meshes: list[Mesh] = []
    solids: list[tuple[float, float, float, float]] = []
    doors: list[Door] = []

    def segment(axis: str, fixed: float, a: float, b: float, door_at: float | None) -> None:
        pieces = [(a - t / 2, b + t / 2)]
        if door_at is not None:
            d0, d1 = door_at - door_width / 2, door_at + door_width / 2
            pieces = [(a - t / 2, d0), (d1, b + t / 2)]
            lo, hi = ((d0, fixed - t / 2), (d1, fixed + t / 2)) if axis == "x" else ((fixed - t / 2, d0), (fixed + t / 2, d1))
            meshes.append(box_from_bounds((lo[0], lo[1], DOOR_HEIGHT_M), (hi[0], hi[1], wall_height), WALL_RGB))
        for p0, p1 in pieces:
            rect = (p0, p1, fixed - t / 2, fixed + t / 2) if axis == "x" else (fixed - t / 2, fixed + t / 2, p0, p1)
            solids.append(rect)
            meshes.append(box_from_bounds((rect[0], rect[2], 0.0), (rect[1], rect[3], wall_height), WALL_RGB))

    def door_pos(a: float, b: float) -> float:
        return float(a + (b - a) * rng.uniform(0.35, 0.65))

    for i, (r, c) in enumerate(cells):
        room = rooms[i]
        # south wall (y = ymin): shared with (r-1, c) or outer
        below = index.get((r - 1, c))
        if below is None:
            segment("x", room.ymin, room.xmin, room.xmax, None)
        # north wall: outer if nobody above; shared walls are drawn by the upper room
        above = index.get((r + 1, c))
        if above is None:
            segment("x", room.ymax, room.xmin, room.xmax, None)
        else:
            at = door_pos(room.xmin, room.xmax)
            segment("x", room.ymax, room.xmin, room.xmax, at)
            doors.append(Door((at, room.ymax), "x", (i, above), door_width))
        left = index.get((r, c - 1))
        if left is None:
            segment("y", room.xmin, room.ymin, room.ymax, None)
        right = index.get((r, c + 1))
        if right is None:
            segment("y", room.xmax, room.ymin, room.ymax, None)
        else:
            at = door_pos(room.ymin, room.ymax)
            segment("y", room.xmax, room.ymin, room.ymax, at)
            doors.append(Door((room.xmax, at), "y", (i, right), door_width))
    return meshes, solids, doors


def _door_keepouts(doors: list[Door]) -> list[tuple[float, float, float, float]]:
    out = []
    for d in doors:
        x, y = d.center_xy
        half = d.width / 2 + 0.25
        if d.wall_axis == "x":
            out.append((x - half, x + half, y - 1.0, y + 1.0))
        else:
            out.append((x - 1.0, x + 1.0, y - half, y + half))
    return out


class _Placer:
    """Rejection sampling of object poses with overlap, door and connectivity checks."""

    def __init__(self, rooms: list[Room], doors: list[Door], grid: FreeGrid, robot_radius: float,
                 rng: np.random.Generator):
        self.rooms = rooms
        self.doors = doors
        self.grid = grid
        self.radius = robot_radius + 0.05
        self.rng = rng
        self.keepouts = _door_keepouts(doors)
        self.floor_rects: list[tuple[float, float, float, float]] = []

    def try_floor(self, model: ObjectModel, room: Room, where: str, anchor: SceneObject | None = None,
                  tries: int = 40) -> tuple[tuple[float, float, float], float] | None:
        interior = room.interior(0.01)
        for _ in range(tries):
            pose = self._candidate(model, room, where, anchor)
            if pose is None:
                continue
            base, yaw = pose
            rect = footprint_rect(model, base, yaw)
            if not _inside(rect, interior):
                continue
            if any(_overlap(rect, r, 0.05) for r in self.floor_rects) or any(_overlap(rect, k) for k in self.keepouts):
                continue
            trial = self.grid.copy()
            trial.mark(rect)
            if not _connected_ok(trial, self.rooms, self.doors, self.radius):
                continue
            self.grid.occupied = trial.occupied
            self.floor_rects.append(rect)
            return base, yaw
        return None

    def _candidate(self, model: ObjectModel, room: Room, where: str, anchor: SceneObject | None
                   ) -> tuple[tuple[float, float, float], float] | None:
        rng = self.rng
        x0, x1, y0, y1 = room.interior(0.02)
        hx, hy = model.half_xy
        if where == "wall":
            side = int(rng.integers(4))
            yaw = (0.0, math.pi, -math.pi / 2, math.pi / 2)[side]
            if side == 0:
                return (float(rng.uniform(x0 + hx, x1 - hx)), y0 + hy, 0.0), yaw
            if side == 1:
                return (float(rng.uniform(x0 + hx, x1 - hx)), y1 - hy, 0.0), yaw
            if side == 2:
                return (x0 + hy, float(rng.uniform(y0 + hx, y1 - hx)), 0.0), yaw
            return (x1 - hy, float(rng.uniform(y0 + hx, y1 - hx)), 0.0), yaw
        if where == "corner":
            cx = x0 + hx + 0.02 if rng.random() < 0.5 else x1 - hx - 0.02
            cy = y0 + hy + 0.02 if rng.random() < 0.5 else y1 - hy - 0.02
            return (cx, cy, 0.0), 0.0
        if where == "centre":
            yaw = 0.0 if rng.random() < 0.5 else math.pi / 2
            mx, my = (hx, hy) if yaw == 0.0 else (hy, hx)
            lo_x, hi_x = x0 + mx + 0.7, x1 - mx - 0.7
            lo_y, hi_y = y0 + my + 0.7, y1 - my - 0.7
            if lo_x > hi_x or lo_y > hi_y:
                return None
            return (float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y)), 0.0), yaw
        if where == "around":
            if anchor is None:
                return None
            tx0, tx1, ty0, ty1 = anchor.footprint(0)
            side = int(rng.integers(4))
            gap = 0.08
            if side == 0:  # south of the table, facing +y
                return (float(rng.uniform(tx0 + hx, tx1 - hx)), ty0 - gap - hy, 0.0), 0.0
            if side == 1:
                return (float(rng.uniform(tx0 + hx, tx1 - hx)), ty1 + gap + hy, 0.0), math.pi
            if side == 2:  # west, facing +x
                return (tx0 - gap - hy, float(rng.uniform(ty0 + hx, ty1 - hx)), 0.0), -math.pi / 2
            return (tx1 + gap + hy, float(rng.uniform(ty0 + hx, ty1 - hx)), 0.0), math.pi / 2
        raise ValueError(f"unknown placement '{where}'")


def place_on_support(model: ObjectModel, support: SceneObject, taken: list[tuple[float, float, float, float]],
                     rng: np.random.Generator, tries: int = 30, face_front: bool = False
                     ) -> tuple[tuple[float, float, float], float] | None:
    """A pose for ``model`` on ``support``'s top (first placement), clear of the rectangles in ``taken``."""
    top = support.support_world(0)
    if top is None:
        return None
    x0, x1, y0, y1, z = top
    sup_yaw = support.placements[0].yaw
    for _ in range(tries):
        yaw = sup_yaw if face_front else sup_yaw + float(rng.integers(4)) * math.pi / 2
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        hx, hy = model.half_xy
        if abs(math.sin(yaw)) > 0.5:
            hx, hy = hy, hx
        lo_x, hi_x = x0 + hx + 0.03, x1 - hx - 0.03
        lo_y, hi_y = y0 + hy + 0.03, y1 - hy - 0.03
        if lo_x > hi_x or lo_y > hi_y:
            return None
        base = (float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y)), z)
        rect = footprint_rect(model, base, yaw)
        if any(_overlap(rect, r, 0.03) for r in taken):
            continue
        return base, yaw
    return None


def pick_color(cls: str, used: dict[str, list[str]], rng: np.random.Generator, avoid: tuple[str, ...] = ()) -> str:
    """The colour least used so far by ``cls`` (ties broken at random), avoiding ``avoid`` when possible."""
    names = [n for n in PALETTE if n not in avoid] or list(PALETTE)
    counts = np.array([used.get(cls, []).count(n) for n in names])
    best = [n for n, c in zip(names, counts, strict=True) if c == counts.min()]
    color = best[int(rng.integers(len(best)))]
    used.setdefault(cls, []).append(color)
    return color


def generate_scene(room_names: list[str], size_range: tuple[float, float], wall_height: float, door_width: float,
                   objects_scale: float, robot_radius: float, rng: np.random.Generator) -> Scene:
    """Rooms, walls, doors, furniture and small objects (all static; events are added later)."""
    rooms, cells, _, _ = _layout_rooms(room_names, size_range, rng)
    wall_meshes, solids, doors = _walls_and_doors(rooms, cells, door_width, wall_height, rng)
    xmin = min(r.xmin for r in rooms)
    xmax = max(r.xmax for r in rooms)
    ymin = min(r.ymin for r in rooms)
    ymax = max(r.ymax for r in rooms)
    floors = [box_from_bounds((r.xmin, r.ymin, -0.02), (r.xmax, r.ymax, 0.0), ROOM_TEMPLATES[r.name]["floor_rgb"])
              for r in rooms]
    ceiling = box_from_bounds((xmin - 0.1, ymin - 0.1, wall_height), (xmax + 0.1, ymax + 0.1, wall_height + 0.02),
                              CEILING_RGB)
    background = merge([*floors, *wall_meshes, ceiling])

    nx = int(math.ceil((xmax - xmin + 1.0) / GRID_RES_M))
    ny = int(math.ceil((ymax - ymin + 1.0) / GRID_RES_M))
    grid = FreeGrid((xmin - 0.5, ymin - 0.5), GRID_RES_M, np.zeros((ny, nx), dtype=bool))
    grid.occupied[:, :] = True
    for r in rooms:
        grid.mark(r.interior(-WALL_THICKNESS_M / 2), False)
    for rect in solids:
        grid.mark(rect, True)

    placer = _Placer(rooms, doors, grid, robot_radius, rng)
    objects: list[SceneObject] = []
    used_colors: dict[str, list[str]] = {}

    def count(lo: int, hi: int) -> int:
        return max(0, int(round(int(rng.integers(lo, hi + 1)) * objects_scale)))

    for room in rooms:
        template = ROOM_TEMPLATES[room.name]
        room_objects: list[SceneObject] = []
        last_table: SceneObject | None = None
        for cls, where, variant, lo, hi in template["furniture"]:
            for _ in range(count(lo, hi)):
                model = build_model(cls, rng, variant)
                pose = placer.try_floor(model, room, where, anchor=last_table)
                if pose is None:
                    continue
                obj = SceneObject(len(objects) + 1, cls, pick_color(cls, used_colors, rng), model,
                                  [Placement(pose[0], pose[1], 0.0, None, room.name)], on_floor=True)
                objects.append(obj)
                room_objects.append(obj)
                if cls == "table":
                    last_table = obj
        supports = [o for o in room_objects if o.model.support_rect is not None]
        taken: dict[int, list[tuple[float, float, float, float]]] = {o.id: [] for o in supports}
        for cls, variant, lo, hi in template["small"]:
            for _ in range(count(lo, hi)):
                allowed = [s for s in supports if s.cls in SUPPORT_PREFERENCE.get(cls, (s.cls,))]
                if not allowed:
                    continue
                model = build_model(cls, rng, variant)
                order = rng.permutation(len(allowed))
                for k in order:
                    support = allowed[int(k)]
                    pose = place_on_support(model, support, taken[support.id], rng,
                                            face_front=cls in ("monitor", "laptop"))
                    if pose is None:
                        continue
                    taken[support.id].append(footprint_rect(model, pose[0], pose[1]))
                    color = pick_color(cls, used_colors, rng, avoid=(support.color,))
                    objects.append(SceneObject(len(objects) + 1, cls, color, model,
                                               [Placement(pose[0], pose[1], 0.0, None, room.name, support.id)],
                                               on_floor=False))
                    break
    return Scene(rooms, doors, objects, background, solids, (xmin, xmax, ymin, ymax), wall_height, grid)
