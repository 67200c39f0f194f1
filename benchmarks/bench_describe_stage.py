"""The describe stage on the demo apartment: this checkout against a baseline revision, in one run.

    .venv/bin/python benchmarks/bench_describe_stage.py [--baseline e72ec08] [--rounds 3] [--work DIR]

The baseline is the code before the issue on long recordings and speed (``e72ec08``), taken with
``git archive`` into the work folder and run with the same interpreter. Each version runs ``daaam
run`` on the same recording (the demo apartment, ``daaam sim --preset apartment --seed 1`` as
``make demo``, unless ``--recording``), so each describes from its own ingest, as a user gets it.
Then ``daaam describe --force`` runs ``--rounds`` times per version, the versions alternating (never
at the same time: this machine is noisy, so the figure to read is the ratio). Printed: the describe
stage's seconds per round and median, the speed-up, the stage's peak memory, and whether the
descriptions (texts and features) are the same. The baseline predates the anytime frame selection,
so the comparison of texts is also made with ``describe.selection.mode=exact`` in this checkout.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def daaam(code: Path, *args: object) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1", "PYTHONPATH": str(code)}
    subprocess.run([sys.executable, "-m", "daaam_cli", *map(str, args)], check=True, env=env, cwd=code,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def describe_record(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())["stages"]["describe"]


def same_descriptions(a: Path, b: Path) -> str:
    import numpy as np
    import pyarrow.parquet as pq

    ta = pq.read_table(a / "describe" / "descriptions.parquet")
    tb = pq.read_table(b / "describe" / "descriptions.parquet")
    if ta.num_rows != tb.num_rows:
        return f"different: {ta.num_rows} against {tb.num_rows} descriptions"
    texts = sum(x == y for x, y in zip(ta.column("text").to_pylist(), tb.column("text").to_pylist(), strict=True))
    fa = np.asarray(ta.column("feature").to_pylist(), np.float32)
    fb = np.asarray(tb.column("feature").to_pylist(), np.float32)
    diff = float(np.abs(fa - fb).max()) if fa.size else 0.0
    return f"{texts} of {ta.num_rows} texts equal, features differ by at most {diff:.3g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="e72ec08", help="git revision of the baseline code")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--recording", type=Path, default=None, help="default: the demo apartment, simulated here")
    ap.add_argument("--work", type=Path, default=None, help="keep recordings and runs here (reused when there)")
    args = ap.parse_args()
    work = (args.work or Path(tempfile.mkdtemp(prefix="bench_describe_stage_"))).resolve()
    work.mkdir(parents=True, exist_ok=True)
    base_code = work / f"code_{args.baseline}"
    if not (base_code / "daaam_cli").is_dir():
        base_code.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(REPO), "archive", args.baseline, "daaam_cli"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base_code)], input=archive, check=True)
    recording = args.recording
    if recording is None:
        recording = work / "sim" / "recording.mcap"
        if not recording.is_file():
            daaam(REPO, "sim", "--out", work / "sim", "--preset", "apartment", "--seed", "1")
    versions = {"baseline": base_code, "this checkout": REPO}
    runs = {name: work / ("run_baseline" if name == "baseline" else "run_now") for name in versions}
    for name, code in versions.items():
        daaam(code, "run", recording.resolve(), "--out", runs[name])  # a no-op when it finished before
    seconds: dict[str, list[float]] = {name: [] for name in versions}
    peaks: dict[str, list[float]] = {name: [] for name in versions}
    for r in range(args.rounds):
        for name, code in versions.items():
            daaam(code, "describe", runs[name], "--force")
            rec = describe_record(runs[name])
            seconds[name].append(float(rec["seconds"]))
            peaks[name].append(float(rec.get("peak_rss_mb") or 0.0))
            print(f"round {r + 1}: {name:14s} describe {seconds[name][-1]:6.1f} s", flush=True)
    print()
    print("| code | describe s (median of rounds) | rounds | peak MB |")
    print("|---|---|---|---|")
    for name in versions:
        rounds = ", ".join(f"{s:.1f}" for s in seconds[name])
        peak = f"{max(peaks[name]):.0f}" if any(peaks[name]) else "-"
        print(f"| {name} | {statistics.median(seconds[name]):.1f} | {rounds} | {peak} |")
    speedup = statistics.median(seconds["baseline"]) / statistics.median(seconds["this checkout"])
    print(f"\nspeed-up (baseline / this checkout): {speedup:.2f}x")
    print(f"default config against the baseline: {same_descriptions(runs['baseline'], runs['this checkout'])}")
    exact = work / "run_now_exact"
    shutil.rmtree(exact, ignore_errors=True)
    shutil.copytree(runs["this checkout"], exact)
    daaam(REPO, "describe", exact, "--force", "--set", "describe.selection.mode=exact")
    print(f"selection exact (as the baseline) against the baseline: {same_descriptions(runs['baseline'], exact)}")


if __name__ == "__main__":
    main()
