"""A sweep as steps: one command per run × stage, with the files it makes and the files it needs.

Both engines run these steps: make through ``DIR/Makefile`` (one target per step, its
prerequisites the real artifact files of the step before, so ``make -C DIR -k -j N`` runs what
is stale and only that), Ray as one task per run. Layout of ``DIR``:

- ``variants/<variant>.yaml``: the variant's config (its file merged with its ``set``
  overrides), rewritten only when its content changes: touching it reruns that variant's runs;
- ``recordings/<name>/``: simulator recordings, rendered once and read by every variant;
- ``runs/<recording>__<variant>/``: one run folder each (runs share nothing but read-only inputs);
- ``logs/<run>/<step>.log``: each step's output.
"""

from __future__ import annotations

import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daaam_cli.artifacts import layout
from daaam_cli.sweep.spec import Recording, Run, Sweep

STAGE_ARTIFACT = {"ingest": layout.FRAMES, "map": layout.MAP_FRAGMENTS, "describe": layout.DESCRIBE_DESCRIPTIONS,
                  "optimize": layout.OPTIMIZE_OBJECTS, "cluster": layout.SCENE_GRAPH,
                  "export": f"{layout.EXPORT_DIR}/scene_graph.json"}
MEMORY_METRICS = "eval/memory.json"
RUN_METRICS = "eval/run/metrics.json"
DONE = ".sweep-done"


@dataclass(frozen=True)
class Step:
    name: str  # ingest, map, …, eval-memory, eval-run, sim
    unit: str  # the run (or sim recording) it belongs to
    target: str  # relative to DIR (or absolute)
    deps: tuple[str, ...]
    argv: tuple[str, ...]  # after the daaam executable

    @property
    def log(self) -> str:
        return f"logs/{self.unit}/{self.name}.log"


def daaam_command() -> list[str]:
    """How a step calls daaam: the console script beside this interpreter, else ``python -m daaam_cli``."""
    script = Path(sys.executable).with_name("daaam")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "daaam_cli"]


def variant_file(name: str) -> str:
    return f"variants/{name}.yaml"


def run_dir(run: Run) -> str:
    return f"runs/{run.name}"


def sim_steps(sweep: Sweep) -> list[Step]:
    steps = []
    for rec in sweep.recordings:
        if rec.sim is None:
            continue
        out = f"recordings/{rec.name}"
        argv = ["sim", "--out", out, "--preset", rec.sim["preset"], "--seed", str(rec.sim["seed"]), "--force"]
        if rec.sim.get("max_frames"):
            argv += ["--max-frames", str(rec.sim["max_frames"])]
        steps.append(Step("sim", rec.name, f"{out}/ground_truth.json", (f"recordings/{rec.name}.spec.yaml",),
                          tuple(argv)))
    return steps


def _source_dep(rec: Recording) -> str:
    return f"recordings/{rec.name}/ground_truth.json" if rec.sim is not None else str(rec.path)


def run_steps(run: Run, sweep: Sweep, out_dir: Path) -> list[Step]:
    """The steps of one run, in order."""
    r = run_dir(run)
    cfg = ("--config", variant_file(run.variant.name))
    vdeps = (variant_file(run.variant.name),) + ((str(run.variant.config),) if run.variant.config else ())
    steps: list[Step] = []
    prev: str | None = None
    for stage in sweep.stages:
        target = f"{r}/{STAGE_ARTIFACT[stage]}"
        if stage == "ingest":
            src = run.recording.source(out_dir)
            src_arg = str(src) if run.recording.sim is None else f"recordings/{run.recording.name}/recording.mcap"
            argv = ("ingest", src_arg, "--out", r, *cfg, "--force")
            deps = (_source_dep(run.recording), *vdeps)
        else:
            argv = (stage, r, *cfg, "--force")
            deps = (str(prev), *vdeps)
        steps.append(Step(stage, run.name, target, deps, argv))
        prev = target
    gt = run.recording.ground_truth_path(out_dir)
    if "memory" in sweep.evaluations and gt is not None:
        gt_arg = f"recordings/{run.recording.name}/ground_truth.json" if run.recording.sim is not None else str(gt)
        steps.append(Step("eval-memory", run.name, f"{r}/{MEMORY_METRICS}", (str(prev), gt_arg),
                          ("eval", "memory", r, "--ground-truth", gt_arg, "--out", f"{r}/{MEMORY_METRICS}")))
    questions = run.recording.questions_path(out_dir)
    if "run" in sweep.evaluations and questions is not None:
        steps.append(Step("eval-run", run.name, f"{r}/{RUN_METRICS}", (str(prev), str(questions), *vdeps),
                          ("eval", "run", r, "--questions", str(questions), "--out", f"{r}/eval/run", *cfg)))
    return steps


def variant_config(variant: Any) -> dict[str, Any]:
    """The variant's config as one mapping: its file, then its ``set`` overrides."""
    import yaml

    from daaam_cli.configuration import parse_override

    data: dict[str, Any] = {}
    if variant.config is not None:
        data = yaml.safe_load(Path(variant.config).read_text()) or {}
    for text in variant.set:
        parts, value = parse_override(text)
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return data


def _write_if_changed(path: Path, text: str) -> None:
    from daaam_cli.artifacts.atomic import write_text_atomic

    if not path.is_file() or path.read_text() != text:
        write_text_atomic(path, text)


def write_inputs(sweep: Sweep, out_dir: Path) -> None:
    """The variant configs and the simulator specs, each rewritten only when its content changed."""
    import yaml

    for v in sweep.variants:
        head = f"# variant '{v.name}' of {sweep.path}" + (f"\n# from {v.config}" if v.config else "") + (
            f"\n# set: {', '.join(v.set)}" if v.set else "")
        body = yaml.safe_dump(variant_config(v), sort_keys=False) if (v.config or v.set) else "{}\n"
        _write_if_changed(out_dir / variant_file(v.name), head + "\n" + body)
    for rec in sweep.recordings:
        if rec.sim is not None:
            _write_if_changed(out_dir / "recordings" / f"{rec.name}.spec.yaml", yaml.safe_dump(rec.sim))


def all_steps(sweep: Sweep, out_dir: Path) -> tuple[list[Step], dict[str, list[Step]]]:
    """(simulator steps, run name → its steps)."""
    return sim_steps(sweep), {run.name: run_steps(run, sweep, out_dir) for run in sweep.runs}


def makefile_text(sweep: Sweep, out_dir: Path) -> str:
    """``DIR/Makefile``: one target per step; ``all`` makes every run."""
    sims, runs = all_steps(sweep, out_dir)
    q = shlex.quote
    lines = [f"# generated by `daaam sweep {sweep.path}`: rerun it after editing the sweep (it rewrites this file)",
             "# make -C DIR -k -j N runs what is stale; a failed step stops only its own run",
             "SHELL := /bin/bash", f"DAAAM ?= {' '.join(q(a) for a in daaam_command())}", ".DELETE_ON_ERROR:",
             ".PHONY: all", "all: " + " ".join(f"runs/{name}/{DONE}" for name in runs), ""]

    def rule(step: Step) -> None:
        lines.append(f"{step.target}: {' '.join(step.deps)}")
        lines.append(f"\t@mkdir -p logs/{step.unit}")
        cmd = "$(DAAAM) " + " ".join(q(a) for a in step.argv)
        lines.append(f"\t@{cmd} > {step.log} 2>&1 || {{ echo \"✗ {step.unit}: {step.name} failed, see "
                     f"{out_dir / step.log}\"; exit 1; }}")
        lines.append("")

    for step in sims:
        rule(step)
    for name, steps in runs.items():
        for step in steps:
            rule(step)
        lines.append(f"runs/{name}/{DONE}: {' '.join(s.target for s in steps)}")
        lines.append(f"\t@touch $@ && echo \"✓ {name}\"")
        lines.append("")
    return "\n".join(lines)


def write_makefile(sweep: Sweep, out_dir: Path) -> Path:
    write_inputs(sweep, out_dir)
    path = out_dir / "Makefile"
    _write_if_changed(path, makefile_text(sweep, out_dir))
    return path
