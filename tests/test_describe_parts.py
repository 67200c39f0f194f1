"""Describe-stage building blocks: windows, gravity alignment, support, majority vote, places."""

from __future__ import annotations

import numpy as np
import pytest

from daaam_cli.describe.context import align_to_up, fragment_geometry, support_of
from daaam_cli.describe.pipeline import majority_vote
from daaam_cli.describe.places import best_views
from daaam_cli.describe.windows import build_window, window_bounds


def test_window_bounds_cover_every_frame_once():
    assert window_bounds(200, 90) == [(0, 90), (90, 180), (180, 200)]
    assert window_bounds(0, 90) == []


def test_build_window_matrices():
    frame = np.array([0, 0, 1, 2, 95, 3])
    frag = np.array([5, 7, 5, -1, 5, 7])
    boxes = np.array([[300, 220, 340, 260], [0, 0, 40, 40], [0, 0, 20, 20], [0, 0, 9, 9], [0, 0, 9, 9],
                      [100, 100, 200, 200]], float)
    area = np.array([1600, 1600, 400, 81, 81, 10000])
    p = build_window(0, 0, 90, frame, frag, boxes, area, (640, 480))
    assert p.frame_indices.tolist() == [0, 1, 3] and p.fragment_ids.tolist() == [5, 7]
    assert p.visible.tolist() == [[True, True], [True, False], [False, True]]
    assert p.quality[0, 0] > p.quality[1, 0]  # centred and larger beats the corner
    assert p.obs_row[2, 1] == 5 and p.obs_row[1, 1] == -1


def test_align_to_up_maps_any_up_to_z():
    for up in ([0, 0, 1], [0, -1, 0], [0.3, -0.9, -0.3], [0, 0, -1]):
        up = np.asarray(up, float) / np.linalg.norm(up)
        R = align_to_up(up)
        np.testing.assert_allclose(R @ up, [0, 0, 1], atol=1e-9)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)


def test_geometry_and_support_in_a_y_down_world():
    up = np.array([0.0, -1.0, 0.0])
    R = align_to_up(up)
    floor_h = -1.5  # floor plane at y = +1.5 (heights are p·up)
    table = np.random.default_rng(0).uniform([-0.6, 0.75, -0.4], [0.6, 1.5, 0.4], (2000, 3))  # y in [0.75, 1.5]
    mug = np.random.default_rng(1).uniform([-0.05, 0.65, -0.05], [0.05, 0.75, 0.05], (200, 3))
    gt = fragment_geometry(table, table.mean(0), R, floor_h)
    gm = fragment_geometry(mug, mug.mean(0), R, floor_h)
    assert abs(gt.bottom_m) < 0.05 and abs(gt.top_m - 0.75) < 0.05 and abs(gt.size_xyz_m[2] - 0.75) < 0.05
    assert abs(gm.bottom_m - 0.75) < 0.03
    assert support_of(0, [gt, gm]) == "the floor"
    assert support_of(1, [gt, gm]) == "another object"


def test_majority_vote_and_ties():
    assert majority_vote(["a", "b", "a"]) == "a"
    assert majority_vote(["a", "b"], [0.2, 0.9]) == "b"
    assert majority_vote([]) == ""


def test_best_views_prefer_centred_and_near():
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    T = np.repeat(np.eye(4)[None], 3, axis=0)
    T[1, 0, 3] = 1.0  # point off-centre
    T[2, 2, 3] = -10.0  # too far
    views = best_views(np.array([0.0, 0.0, 2.0]), T, K, (640, 480), 4.0, n=3, min_separation=1)
    assert views[0] == 0 and 2 not in views


class _CountingEmbedder:
    """Records each call's texts; a text's vector is its length and its first character."""

    dim = 2

    def __init__(self, fail_on: str | None = None) -> None:
        self.calls: list[list[str]] = []
        self.fail_on = fail_on

    def embed(self, texts):
        self.calls.append(list(texts))
        if self.fail_on in texts:
            raise ValueError(f"cannot embed {self.fail_on!r}")
        return np.array([[len(t), ord(t[0])] for t in texts], np.float32)


@pytest.mark.parametrize("threaded", [False, True])
def test_text_batches_embed_each_text_once_in_groups_fixed_by_the_texts_order(threaded):
    from concurrent.futures import ThreadPoolExecutor

    from daaam_cli.core.workers import InlineExecutor
    from daaam_cli.describe.text_batches import TextBatches

    emb = _CountingEmbedder()
    with (ThreadPoolExecutor(1) if threaded else InlineExecutor()) as pool:
        batches = TextBatches(lambda: emb, pool, group=3)
        batches.add(["a", "bb", "a"])  # two new texts: nothing sent yet
        assert emb.calls == []
        batches.add(["ccc", "dddd", "bb"])  # the third new text fills a group
        vecs = batches.vectors(["ccc", "e", "a", "e"])  # "e" is new: a last group of one
    assert emb.calls == [["a", "bb", "ccc"], ["dddd", "e"]]  # the same groups with a thread or without
    assert vecs.tolist() == [[3, ord("c")], [1, ord("e")], [1, ord("a")], [1, ord("e")]]
    assert batches.groups == 2 and batches.distinct == 5
    assert batches.vectors([]).shape == (0, 2)


def test_text_batches_raise_the_embedders_error_where_the_vectors_are_asked_for():
    from concurrent.futures import ThreadPoolExecutor

    from daaam_cli.describe.text_batches import TextBatches

    with ThreadPoolExecutor(1) as pool:
        batches = TextBatches(lambda: _CountingEmbedder(fail_on="bad"), pool, group=2)
        batches.add(["good", "bad"])  # submitted; its error waits for the caller
        with pytest.raises(ValueError, match="cannot embed 'bad'"):
            batches.vectors(["good"])
