"""Object classes built from primitives, the named colour palette, and the walking person.

Every model is built in its own frame: footprint centred on the origin, standing on z = 0,
front facing +y. Models are single-coloured (the person has skin, shirt and trousers; its
``color`` is the shirt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daaam_cli.sim.primitives import Mesh, box, cylinder, frustum, merge, rot_x, sphere

# Saturated colours that differ in hue (or, for white/black, strongly in lightness), so that a
# nearest-named-colour classifier in CIELAB recovers them from pixels shaded down to 35 % of
# their linear light (the darkest a simulated surface gets, see render.py).
PALETTE: dict[str, tuple[int, int, int]] = {
    "red": (210, 35, 35),
    "green": (40, 160, 60),
    "blue": (35, 75, 210),
    "yellow": (235, 205, 30),
    "orange": (245, 130, 20),
    "purple": (130, 50, 180),
    "pink": (240, 120, 180),
    "cyan": (30, 185, 200),
    "white": (235, 235, 235),
    "black": (35, 35, 35),
}

FURNITURE_CLASSES = ("table", "chair", "sofa", "bed", "shelf", "cabinet", "lamp", "plant", "bin", "box")
SMALL_CLASSES = ("mug", "bottle", "monitor", "laptop", "book", "vase", "box", "plant")
ALL_CLASSES = ("table", "chair", "sofa", "bed", "shelf", "cabinet", "box", "mug", "bottle", "plant", "monitor",
               "lamp", "laptop", "bin", "book", "vase")
# Classes that never occur in a simulated scene: true negatives for binary questions.
ABSENT_CLASSES = ("bicycle", "piano", "guitar", "umbrella", "television", "refrigerator", "backpack", "clock")

PERSON_CLASS = "person"
SKIN_RGB = (225, 180, 150)
TROUSERS_RGB = (60, 60, 70)


@dataclass
class ObjectModel:
    """A class instance in its own frame. ``support_rect``: (x0, x1, y0, y1, z) of a top that holds things."""

    cls: str
    mesh: Mesh
    half_xy: tuple[float, float]
    height: float
    support_rect: tuple[float, float, float, float, float] | None = None


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _legs(x: float, y: float, h: float, t: float) -> list[Mesh]:
    return [box((t, t, h), (sx * x, sy * y, h / 2)) for sx in (-1, 1) for sy in (-1, 1)]


def table(rng: np.random.Generator, low: bool = False) -> ObjectModel:
    L, W = _u(rng, 1.1, 1.5), _u(rng, 0.7, 0.9)
    if low:
        L, W = _u(rng, 0.9, 1.2), _u(rng, 0.5, 0.65)
    H = 0.45 if low else 0.75
    top = box((L, W, 0.04), (0, 0, H - 0.02))
    legs = _legs(L / 2 - 0.06, W / 2 - 0.06, H - 0.04, 0.05)
    return ObjectModel("table", merge([top, *legs]), (L / 2, W / 2), H, (-L / 2, L / 2, -W / 2, W / 2, H))


def chair(rng: np.random.Generator) -> ObjectModel:
    s = _u(rng, 0.42, 0.5)
    seat_h = 0.45
    back_h = _u(rng, 0.4, 0.5)
    seat = box((s, s, 0.05), (0, 0, seat_h - 0.025))
    # back on the -y side, so the chair faces +y
    back = box((s, 0.05, back_h), (0, -s / 2 + 0.025, seat_h + back_h / 2))
    legs = _legs(s / 2 - 0.03, s / 2 - 0.03, seat_h - 0.05, 0.04)
    return ObjectModel("chair", merge([seat, back, *legs]), (s / 2, s / 2), seat_h + back_h)


def sofa(rng: np.random.Generator) -> ObjectModel:
    L, D = _u(rng, 1.7, 2.1), _u(rng, 0.8, 0.9)
    base = box((L, D, 0.42), (0, 0, 0.21))
    back = box((L, 0.2, 0.45), (0, -D / 2 + 0.1, 0.42 + 0.225))
    arms = [box((0.18, D, 0.2), (sx * (L / 2 - 0.09), 0, 0.52)) for sx in (-1, 1)]
    return ObjectModel("sofa", merge([base, back, *arms]), (L / 2, D / 2), 0.87)


def bed(rng: np.random.Generator) -> ObjectModel:
    W, L = _u(rng, 1.4, 1.6), 2.0
    frame = box((W, L, 0.35), (0, 0, 0.175))
    mattress = box((W - 0.06, L - 0.1, 0.2), (0, 0.03, 0.45))
    head = box((W, 0.06, 1.0), (0, -L / 2 + 0.03, 0.5))
    return ObjectModel("bed", merge([frame, mattress, head]), (W / 2, L / 2), 1.0)


def shelf(rng: np.random.Generator) -> ObjectModel:
    W, D, H = _u(rng, 0.8, 1.0), 0.35, _u(rng, 1.0, 1.2)
    t = 0.03
    parts = [box((t, D, H), (sx * (W / 2 - t / 2), 0, H / 2)) for sx in (-1, 1)]
    parts.append(box((W, t, H), (0, -D / 2 + t / 2, H / 2)))
    for z in (0.05, H / 2, H - t / 2):
        parts.append(box((W - 2 * t, D - t, t), (0, t / 2, z)))
    return ObjectModel("shelf", merge(parts), (W / 2, D / 2), H, (-W / 2, W / 2, -D / 2, D / 2, H))


def cabinet(rng: np.random.Generator, small: bool = False) -> ObjectModel:
    W, D, H = (_u(rng, 0.45, 0.55), 0.4, _u(rng, 0.5, 0.6)) if small else (_u(rng, 0.6, 0.9), 0.45, _u(rng, 0.8, 0.95))
    body = box((W, D, H), (0, 0, H / 2))
    handle = box((0.12, 0.03, 0.03), (0, D / 2 + 0.015, H - 0.12))
    return ObjectModel("cabinet", merge([body, handle]), (W / 2, D / 2 + 0.03), H, (-W / 2, W / 2, -D / 2, D / 2, H))


def lamp(rng: np.random.Generator) -> ObjectModel:
    H = _u(rng, 1.4, 1.6)
    base = cylinder(0.15, 0.03, (0, 0, 0))
    pole = cylinder(0.015, H - 0.28, (0, 0, 0.03), segments=8)
    shade = frustum(0.2, 0.12, 0.25, (0, 0, H - 0.25))
    return ObjectModel("lamp", merge([base, pole, shade]), (0.2, 0.2), H)


def plant(rng: np.random.Generator, small: bool = False) -> ObjectModel:
    if small:
        r_pot, h_pot, r_leaf = _u(rng, 0.06, 0.08), 0.1, _u(rng, 0.1, 0.13)
    else:
        r_pot, h_pot, r_leaf = _u(rng, 0.16, 0.2), 0.35, _u(rng, 0.3, 0.38)
    pot = frustum(r_pot * 0.8, r_pot, h_pot, (0, 0, 0))
    leaves = sphere(r_leaf, (0, 0, h_pot + r_leaf * 1.1), scale_xyz=(1.0, 1.0, 1.2))
    return ObjectModel("plant", merge([pot, leaves]), (r_leaf, r_leaf), h_pot + r_leaf * 2.3)


def bin_(rng: np.random.Generator) -> ObjectModel:
    r, h = _u(rng, 0.14, 0.18), _u(rng, 0.35, 0.45)
    return ObjectModel("bin", frustum(r * 0.85, r, h, (0, 0, 0)), (r, r), h)


def box_obj(rng: np.random.Generator, small: bool = False) -> ObjectModel:
    if small:
        sx, sy, sz = _u(rng, 0.15, 0.25), _u(rng, 0.12, 0.2), _u(rng, 0.1, 0.18)
    else:
        sx, sy, sz = _u(rng, 0.35, 0.5), _u(rng, 0.3, 0.45), _u(rng, 0.3, 0.45)
    return ObjectModel("box", box((sx, sy, sz), (0, 0, sz / 2)), (sx / 2, sy / 2), sz)


def mug(rng: np.random.Generator) -> ObjectModel:
    r, h = _u(rng, 0.04, 0.05), _u(rng, 0.09, 0.11)
    body = cylinder(r, h, (0, 0, 0), segments=16)
    # a C-shaped handle on +x made of three small boxes
    t = 0.012
    handle = [box((0.035, t, t), (r + 0.0175, 0, h * 0.8)), box((0.035, t, t), (r + 0.0175, 0, h * 0.25)),
              box((t, t, h * 0.55 + t), (r + 0.035 - t / 2, 0, h * 0.525))]
    return ObjectModel("mug", merge([body, *handle]), (r + 0.035, r), h)


def bottle(rng: np.random.Generator) -> ObjectModel:
    r, h = _u(rng, 0.03, 0.04), _u(rng, 0.17, 0.22)
    body = cylinder(r, h, (0, 0, 0), segments=16)
    shoulder = frustum(r, 0.015, 0.04, (0, 0, h), segments=16)
    neck = cylinder(0.014, 0.05, (0, 0, h + 0.04), segments=10)
    return ObjectModel("bottle", merge([body, shoulder, neck]), (r, r), h + 0.09)


def monitor(rng: np.random.Generator) -> ObjectModel:
    w, sh = _u(rng, 0.5, 0.6), _u(rng, 0.3, 0.36)
    base = box((0.22, 0.16, 0.02), (0, 0, 0.01))
    neck = box((0.04, 0.03, 0.12), (0, -0.02, 0.08))
    screen = box((w, 0.035, sh), (0, -0.01, 0.12 + sh / 2))
    return ObjectModel("monitor", merge([base, neck, screen]), (w / 2, 0.08), 0.12 + sh)


def laptop(rng: np.random.Generator) -> ObjectModel:
    w, d = _u(rng, 0.3, 0.36), _u(rng, 0.22, 0.25)
    base = box((w, d, 0.02), (0, 0, 0.01))
    screen = box((w, 0.012, d), (0, 0, d / 2)).transformed(rot_x(np.deg2rad(-15)), (0, -d / 2 + 0.01, 0.02))
    return ObjectModel("laptop", merge([base, screen]), (w / 2, d / 2), 0.02 + d * np.cos(np.deg2rad(15)))


def book(rng: np.random.Generator) -> ObjectModel:
    sx, sy, sz = _u(rng, 0.2, 0.25), _u(rng, 0.14, 0.18), _u(rng, 0.03, 0.05)
    return ObjectModel("book", box((sx, sy, sz), (0, 0, sz / 2)), (sx / 2, sy / 2), sz)


def vase(rng: np.random.Generator) -> ObjectModel:
    r, h = _u(rng, 0.06, 0.08), _u(rng, 0.2, 0.28)
    lower = frustum(r * 0.7, r, h * 0.6, (0, 0, 0), segments=16)
    upper = frustum(r, r * 0.55, h * 0.4, (0, 0, h * 0.6), segments=16)
    return ObjectModel("vase", merge([lower, upper]), (r, r), h)


def build_model(cls: str, rng: np.random.Generator, variant: str = "") -> ObjectModel:
    """A random instance of ``cls``; ``variant`` is "small" (on furniture) or "low" (coffee table)."""
    small = variant == "small"
    builders = {
        "table": lambda: table(rng, low=variant == "low"),
        "chair": lambda: chair(rng),
        "sofa": lambda: sofa(rng),
        "bed": lambda: bed(rng),
        "shelf": lambda: shelf(rng),
        "cabinet": lambda: cabinet(rng, small=small),
        "lamp": lambda: lamp(rng),
        "plant": lambda: plant(rng, small=small),
        "bin": lambda: bin_(rng),
        "box": lambda: box_obj(rng, small=small),
        "mug": lambda: mug(rng),
        "bottle": lambda: bottle(rng),
        "monitor": lambda: monitor(rng),
        "laptop": lambda: laptop(rng),
        "book": lambda: book(rng),
        "vase": lambda: vase(rng),
    }
    if cls not in builders:
        raise KeyError(f"unknown object class '{cls}'")
    return builders[cls]()


# -- the walking person -----------------------------------------------------------------------

PERSON_HEIGHT_M = 1.72


def person_mesh(shirt_rgb: tuple[int, int, int], phase_rad: float) -> Mesh:
    """A person in its own frame (facing +y, feet on z = 0); legs and arms swing with ``phase_rad``."""
    swing = 0.45 * np.sin(phase_rad)
    hip_z = leg_len = 0.88
    parts = []
    for side, sgn in ((-0.1, 1.0), (0.1, -1.0)):
        leg = box((0.13, 0.14, leg_len), (0, 0, -leg_len / 2), TROUSERS_RGB)
        parts.append(leg.transformed(rot_x(sgn * swing), (side, 0, hip_z)))
    parts.append(box((0.4, 0.22, 0.58), (0, 0, hip_z + 0.29), shirt_rgb))
    for side, sgn in ((-0.25, -1.0), (0.25, 1.0)):
        arm = box((0.09, 0.09, 0.58), (0, 0, -0.29), shirt_rgb)
        parts.append(arm.transformed(rot_x(sgn * swing * 0.8), (side, 0, hip_z + 0.56)))
    parts.append(sphere(0.11, (0, 0, PERSON_HEIGHT_M - 0.11), SKIN_RGB, rings=8, segments=12))
    return merge(parts)


def person_rest_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(min_xyz, max_xyz) of the standing person in its own frame."""
    return person_mesh((0, 0, 0), 0.0).bounds()
