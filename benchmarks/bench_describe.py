"""Describer throughput: the ``hf`` path with a tiny random model at batch 1 vs 64, and the
``attributes`` describer on 640×480 frames with ~64 masks.

    .venv/bin/python benchmarks/bench_describe.py [--frames 4] [--tokens 16]

The tiny model (tests/tiny_vlm.py: 2-layer CLIP tower, 2-layer Llama, hidden size 32) makes
the numbers a measure of the batching machinery — preprocessing, padding, generation
overhead per call — not of a real model's FLOPs. Single-threaded torch, as in the pipeline.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

from daaam_cli.models.colors import PALETTE_SRGB  # noqa: E402
from daaam_cli.models.describer import DescribeItem, DescribeQueue  # noqa: E402


def synthetic_frame(rng: np.random.Generator, n_masks: int = 64, h: int = 480, w: int = 640) -> list[DescribeItem]:
    """A 640×480 frame of shaded objects (palette colours, noise) and one mask per object."""
    image = rng.integers(70, 130, (h, w, 3)).astype(np.uint8)
    names = list(PALETTE_SRGB)
    yy, xx = np.mgrid[:h, :w]
    items = []
    for _ in range(n_masks):
        rh, rw = rng.integers(15, 90, 2)
        cy, cx = rng.integers(rh, h - rh), rng.integers(rw, w - rw)
        if rng.random() < 0.5:
            mask = ((yy - cy) / rh) ** 2 + ((xx - cx) / rw) ** 2 < 1.0
        else:
            mask = (abs(yy - cy) < rh) & (abs(xx - cx) < rw)
        rgb = np.asarray(PALETTE_SRGB[names[rng.integers(len(names))]], float)
        shade = 0.6 + 0.4 * np.clip((xx[mask] - cx) / (2 * rw) + 0.5, 0, 1)
        noise = rng.normal(0, 3, (mask.sum(), 3))
        image[mask] = np.clip(rgb[None] * shade[:, None] + noise, 0, 255).astype(np.uint8)
        size = rng.uniform(0.05, 1.5, 3)
        items.append(DescribeItem(image, mask, size_xyz_m=size, height_above_floor_m=float(rng.choice([0.0, 0.75])),
                                  support=None, nearby=["the table"]))
    return items


def bench_attributes(frames: list[list[DescribeItem]]) -> None:
    from daaam_cli.models.attribute_describer import AttributeDescriber

    describer = AttributeDescriber()
    n = sum(len(f) for f in frames)
    t0 = time.perf_counter()
    for f in frames:
        describer.describe(f)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    for f in frames:
        describer.describe(f)
    warm = time.perf_counter() - t0
    print(f"attributes: {n} fragments on {len(frames)} frames of 640x480 ({n // len(frames)} masks each)")
    print(f"  cold colour cache: {n / cold:8.1f} fragments/s   ({cold / len(frames) * 1e3:.0f} ms/frame)")
    print(f"  warm colour cache: {n / warm:8.1f} fragments/s   ({warm / len(frames) * 1e3:.0f} ms/frame)")


def bench_hf(items: list[DescribeItem], tokens: int) -> None:
    import torch
    from tiny_vlm import build_tiny_llava

    from daaam_cli.models.hf_describer import HFDescriber

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        folder = build_tiny_llava(Path(tmp) / "tiny_llava")
        describer = HFDescriber(folder, max_new_tokens=tokens, max_batch=64, torch_threads=1)
        # Random weights never emit EOS early: every item generates `tokens` tokens.
        describer.model.generation_config.eos_token_id = None
        describer.describe(items[:2])  # warm-up
        n1 = 16
        t0 = time.perf_counter()
        for it in items[:n1]:
            describer.describe([it])
        batch1 = n1 / (time.perf_counter() - t0)
        queue = DescribeQueue(describer, min_pending=32, max_batch=64)
        queue.submit_many(items[:64])
        t0 = time.perf_counter()
        results = queue.flush()
        batch64 = len(results) / (time.perf_counter() - t0)
    print(f"hf (tiny random LLaVA, {tokens} new tokens, 1 thread):")
    print(f"  batch  1: {batch1:8.1f} fragments/s")
    print(f"  batch 64: {batch64:8.1f} fragments/s   (queue batches {queue.stats.batch_sizes})")
    print(f"  ratio batch 64 / batch 1: {batch64 / batch1:.1f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8, help="640x480 frames for the attributes describer")
    ap.add_argument("--tokens", type=int, default=16, help="new tokens per description for the hf path")
    ap.add_argument("--skip-hf", action="store_true")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    frames = [synthetic_frame(rng) for _ in range(args.frames)]
    bench_attributes(frames)
    if not args.skip_hf:
        bench_hf(frames[0], args.tokens)


if __name__ == "__main__":
    main()
