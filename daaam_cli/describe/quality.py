"""View-quality score of one fragment observation (paper §3B, eq. after (2)).

``q = α·q_pos + (1 − α)·q_size`` with ``α = 0.5`` (the authors' value):

* ``q_pos`` — position entropy. With the normalised mask centre ``u = cx / W``,
  ``v = cy / H`` (both in [0, 1]) each axis is read as a Bernoulli distribution
  ``(u, 1 − u)`` and ``(v, 1 − v)``; its binary entropy ``h(u) = −u ln u − (1−u) ln(1−u)``
  is ``ln 2`` at the image centre line and ``0`` on the border. The paper asks for the
  maximum when the object is centred and the minimum at the frame boundary, and the design
  asks for ``H / ln 4``. Two readings of "the entropy of the normalised coordinates":

  - ``"product"`` (default): ``q_pos = h(u)·h(v) / (ln 2)²``. This is 1 (``H = ln 4``) at
    the centre and 0 on *every* border, so an object whose centre lies on an image edge
    (and is therefore cut off) gets no position credit.
  - ``"sum"``: ``q_pos = (h(u) + h(v)) / ln 4``, the literal joint entropy of the four values
    ``{u, 1−u, v, 1−v}`` (``−Σ c ln c``). Also 1 at the centre, but 0 only in the corners
    and up to 0.5 on an edge.

* ``q_size = tanh(area_px / (10·A_min))`` with ``A_min = 300`` px: about 0.1 at ``A_min``,
  0.76 at ``10·A_min`` and saturating above, so tiny masks are penalised and all large ones
  look alike.

Everything is vectorised: pass arrays of any (broadcastable) shape, e.g. frames × fragments.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

ALPHA = 0.5
"""Weight of the position term (paper: α = 0.5)."""

MIN_AREA_PX = 300.0
"""``A_min`` of the size term in pixels (authors' code release)."""

PositionMode = Literal["product", "sum"]

_LN2 = float(np.log(2.0))


def _binary_entropy(p: np.ndarray) -> np.ndarray:
    """``−p ln p − (1−p) ln(1−p)`` in nats with ``0 ln 0 = 0``; ``p`` is clipped to [0, 1]."""
    p = np.clip(p, 0.0, 1.0)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(p > 0.0, p * np.log(p), 0.0) + np.where(q > 0.0, q * np.log(q), 0.0))
    return np.maximum(h, 0.0)


def position_score(u: ArrayLike, v: ArrayLike, mode: PositionMode = "product") -> np.ndarray:
    """Position term ``q_pos`` in [0, 1] from normalised centre coordinates.

    ``u = cx / width``, ``v = cy / height`` (values outside [0, 1] are clipped to the border).
    ``mode`` selects the reading of the entropy (see the module docstring).
    """
    hu = _binary_entropy(np.asarray(u, dtype=np.float64))
    hv = _binary_entropy(np.asarray(v, dtype=np.float64))
    if mode == "product":
        return np.clip(hu * hv / (_LN2 * _LN2), 0.0, 1.0)
    if mode == "sum":
        return np.clip((hu + hv) / (2.0 * _LN2), 0.0, 1.0)
    raise ValueError(f"position mode must be 'product' or 'sum', got {mode!r}")


def size_score(area_px: ArrayLike, min_area_px: float = MIN_AREA_PX) -> np.ndarray:
    """Size term ``q_size = tanh(area_px / (10·min_area_px))`` in [0, 1) (negative areas → 0)."""
    if min_area_px <= 0:
        raise ValueError(f"min_area_px must be > 0, got {min_area_px!r}")
    area = np.maximum(np.asarray(area_px, dtype=np.float64), 0.0)
    return np.tanh(area / (10.0 * float(min_area_px)))


def view_quality(
    center_x_px: ArrayLike,
    center_y_px: ArrayLike,
    area_px: ArrayLike,
    image_width_px: ArrayLike,
    image_height_px: ArrayLike,
    *,
    alpha: float = ALPHA,
    min_area_px: float = MIN_AREA_PX,
    position_mode: PositionMode = "product",
) -> np.ndarray:
    """View quality ``q ∈ [0, 1]`` of mask observations, elementwise over broadcast inputs.

    ``center_x_px`` / ``center_y_px``: mask centre in pixels (column, row; origin top-left).
    ``area_px``: mask area in pixels. ``image_width_px`` / ``image_height_px``: image size
    (scalars or arrays). Returns float64 of the broadcast shape.
    """
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")
    width = np.asarray(image_width_px, dtype=np.float64)
    height = np.asarray(image_height_px, dtype=np.float64)
    if np.any(width <= 0) or np.any(height <= 0):
        raise ValueError("image width and height must be > 0")
    u = np.asarray(center_x_px, dtype=np.float64) / width
    v = np.asarray(center_y_px, dtype=np.float64) / height
    q_pos = position_score(u, v, mode=position_mode)
    q_size = size_score(area_px, min_area_px)
    return alpha * q_pos + (1.0 - alpha) * q_size
