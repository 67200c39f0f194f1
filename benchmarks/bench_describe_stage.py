"""The describe stage on the demo apartment: this checkout against a baseline revision, in one run.

    .venv/bin/python benchmarks/bench_describe_stage.py [--baseline e72ec08] [--rounds 2] [--work DIR]

The baseline is the code before the issue on long recordings and speed (``e72ec08``), taken with
``git archive`` into the work folder and run with the same interpreter. The recording is the demo
apartment (``daaam sim --preset apartment --seed 1``, as ``make demo``) unless ``--recording``.
Two measurements, each ``--rounds`` times with the versions alternating (never at the same time:
this machine is noisy, so the figure to read is the ratio):

* **demo**: ``daaam run --force`` of each version, as ``make demo`` runs it; the describe stage's
  seconds from ``run.json``.
* **alone**: ``daaam describe --force`` on that run folder: the stage in a process of its own.

Then the descriptions: the baseline describes a copy of this checkout's map (with the baseline's
own frames.parquet, the same frames in its row groups), and this checkout describes it with
``describe.selection.mode=exact`` (the baseline predates the anytime selection): texts and features
must be the same. The default (anytime) selection's texts are compared too, for information.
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


def copy_run(src: Path, dst: Path) -> Path:
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(src, dst)
    return dst


def table(title: str, seconds: dict[str, list[float]]) -> float:
    print(f"\n{title}\n\n| code | describe s (median) | rounds |\n|---|---|---|")
    for name, values in seconds.items():
        print(f"| {name} | {statistics.median(values):.1f} | {', '.join(f'{v:.1f}' for v in values)} |")
    speedup = statistics.median(seconds["baseline"]) / statistics.median(seconds["this checkout"])
    print(f"\nspeed-up (baseline / this checkout): {speedup:.2f}x")
    return speedup


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="e72ec08", help="git revision of the baseline code")
    ap.add_argument("--rounds", type=int, default=2)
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
    runs = {"baseline": work / "run_baseline", "this checkout": work / "run_now"}
    demo: dict[str, list[float]] = {name: [] for name in versions}
    alone: dict[str, list[float]] = {name: [] for name in versions}
    peaks: dict[str, list[float]] = {name: [] for name in versions}
    for r in range(args.rounds):
        for name, code in versions.items():
            daaam(code, "run", recording.resolve(), "--out", runs[name], "--force")
            demo[name].append(float(describe_record(runs[name])["seconds"]))
            print(f"round {r + 1}: {name:14s} daaam run: describe {demo[name][-1]:6.1f} s", flush=True)
    for r in range(args.rounds):
        for name, code in versions.items():
            daaam(code, "describe", runs[name], "--force")
            rec = describe_record(runs[name])
            alone[name].append(float(rec["seconds"]))
            peaks[name].append(float(rec.get("peak_rss_mb") or 0.0))
            print(f"round {r + 1}: {name:14s} daaam describe: {alone[name][-1]:6.1f} s", flush=True)
    table("In the demo (`daaam run`):", demo)
    table("Alone (`daaam describe --force`):", alone)
    summary = json.loads((runs["this checkout"] / "describe" / "summary.json").read_text())
    print(f"\nthis checkout: peak {max(peaks['this checkout']):.0f} MB in the stage's process, "
          f"{summary['embedding'].get('process_peak_rss_mb')} MB in the embedder's; "
          f"{summary['embedding']['distinct_texts']} distinct of {summary['embedding']['texts']} texts, "
          f"{summary['embedding']['ms_per_text']} ms per text")
    one_map = copy_run(runs["this checkout"], work / "run_same_map_baseline")
    shutil.copy2(runs["baseline"] / "ingest" / "frames.parquet", one_map / "ingest" / "frames.parquet")
    daaam(base_code, "describe", one_map, "--force")
    exact = copy_run(runs["this checkout"], work / "run_same_map_exact")
    daaam(REPO, "describe", exact, "--force", "--set", "describe.selection.mode=exact")
    print(f"one map, selection exact in both: {same_descriptions(one_map, exact)}")
    print(f"one map, this checkout's default (anytime) selection: {same_descriptions(one_map, runs['this checkout'])}")


if __name__ == "__main__":
    main()
