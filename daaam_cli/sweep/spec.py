"""The sweep file: recordings × configuration variants → one run each, checked whole before
anything runs.

```yaml
recordings:                       # paths and globs (relative to this file), or simulator specs
  - ../shared/data/7scenes_redkitchen_tsdf
  - path: bags/*.bag
    ground_truth: null            # a daaam sim ground_truth.json for `eval memory`, if any
    questions: null               # NaVQA / OC-NaVQA questions for `eval run`, if any
  - sim: {preset: small, seeds: 1-3}   # rendered once into DIR/recordings/, reused by every variant
variants:                         # name → a config file and/or --set overrides; {} is the defaults
  default: {}
  oracle: {set: [map.segmenter.name=oracle]}
stages: [ingest, map, describe, optimize, cluster, export]   # a prefix of the pipeline (default: all)
evaluations: [memory]             # memory (where there is simulator ground truth), run (where questions are given)
```

Every error is one line naming the file and the entry (:class:`~daaam_cli.errors.ConfigError`).
"""

from __future__ import annotations

import difflib
import glob
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daaam_cli.errors import ConfigError

STAGES = ("ingest", "map", "describe", "optimize", "cluster", "export")
EVALUATIONS = ("memory", "run")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class Recording:
    name: str  # unique, file-name safe
    path: Path | None = None  # a recording on disk (absolute)
    sim: dict[str, Any] | None = None  # {"preset": ..., "seed": ...} rendered into DIR/recordings/<name>/
    ground_truth: Path | None = None
    questions: Path | None = None

    def source(self, out_dir: Path) -> Path:
        """The recording file or folder a run reads."""
        return self.path if self.path is not None else out_dir / "recordings" / self.name / "recording.mcap"

    def ground_truth_path(self, out_dir: Path) -> Path | None:
        if self.sim is not None:
            return out_dir / "recordings" / self.name / "ground_truth.json"
        return self.ground_truth

    def questions_path(self, out_dir: Path) -> Path | None:
        if self.questions is not None:
            return self.questions
        return None


@dataclass(frozen=True)
class Variant:
    name: str
    config: Path | None = None  # absolute
    set: tuple[str, ...] = ()


@dataclass(frozen=True)
class Run:
    recording: Recording
    variant: Variant

    @property
    def name(self) -> str:
        return f"{self.recording.name}__{self.variant.name}"


@dataclass(frozen=True)
class Sweep:
    path: Path  # the sweep file (absolute)
    recordings: tuple[Recording, ...]
    variants: tuple[Variant, ...]
    stages: tuple[str, ...] = STAGES
    evaluations: tuple[str, ...] = ("memory",)
    resources: dict[str, float] = field(default_factory=lambda: {"num_cpus": 1.0})

    @property
    def runs(self) -> list[Run]:
        return [Run(r, v) for r in self.recordings for v in self.variants]


def _unknown(where: str, keys: set[str], known: tuple[str, ...]) -> None:
    for key in sorted(keys - set(known)):
        close = difflib.get_close_matches(key, known, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else f"; known keys: {', '.join(known)}"
        raise ConfigError(f"{where}: unknown key '{key}'{hint}")


def _seeds(value: Any, where: str) -> list[int]:
    if isinstance(value, bool):
        raise ConfigError(f"{where}: seeds must be integers, a list or a range like 1-5, found {value!r}")
    if isinstance(value, int):
        return [value]
    if isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        return list(value)
    if isinstance(value, str):
        m = re.fullmatch(r"\s*(\d+)\s*-\s*(\d+)\s*", value)
        if m and int(m.group(1)) <= int(m.group(2)):
            return list(range(int(m.group(1)), int(m.group(2)) + 1))
    raise ConfigError(f"{where}: seeds must be integers, a list or a range like 1-5, found {value!r}")


def _file(base: Path, value: Any, where: str, *, must_exist: bool = True) -> Path:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{where}: expected a path, found {value!r}")
    path = (base / value).resolve() if not Path(value).is_absolute() else Path(value)
    if must_exist and not path.exists():
        raise ConfigError(f"{where}: '{value}' does not exist (looked for {path})")
    return path


def _safe_name(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("._") or "recording"
    return name


def _recordings(items: Any, base: Path, where: str) -> list[Recording]:
    from daaam_cli.sim.stage import known_presets

    if not isinstance(items, list) or not items:
        raise ConfigError(f"{where}: 'recordings' must be a non-empty list")
    out: list[Recording] = []
    for k, item in enumerate(items):
        at = f"{where}: recordings[{k}]"
        if isinstance(item, str):
            item = {"path": item}
        if not isinstance(item, dict):
            raise ConfigError(f"{at}: expected a path, a glob or a mapping (path: / sim:), found {item!r}")
        if "sim" in item:
            _unknown(at, set(item), ("sim", "name"))
            sim = item["sim"]
            if not isinstance(sim, dict):
                raise ConfigError(f"{at}: 'sim' must be a mapping like {{preset: small, seeds: 1-3}}")
            _unknown(f"{at}.sim", set(sim), ("preset", "seeds", "max_frames"))
            preset = sim.get("preset", "small")
            if preset not in known_presets():
                raise ConfigError(f"{at}.sim: unknown preset '{preset}'; known: {', '.join(known_presets())}")
            max_frames = sim.get("max_frames")
            if max_frames is not None and (not isinstance(max_frames, int) or isinstance(max_frames, bool)
                                           or max_frames < 1):
                raise ConfigError(f"{at}.sim: max_frames must be a positive integer, found {max_frames!r}")
            for seed in _seeds(sim.get("seeds", 1), f"{at}.sim.seeds"):
                spec = {"preset": preset, "seed": seed, **({"max_frames": max_frames} if max_frames else {})}
                out.append(Recording(f"{item.get('name') or 'sim-' + preset}-s{seed}", sim=spec))
            continue
        _unknown(at, set(item), ("path", "name", "ground_truth", "questions"))
        raw = item.get("path")
        if not isinstance(raw, str) or not raw.strip():
            raise ConfigError(f"{at}: expected 'path' (a recording, dataset folder or glob) or 'sim'")
        pattern = raw if Path(raw).is_absolute() else str(base / raw)
        matches = sorted(glob.glob(pattern)) if glob.has_magic(raw) else [pattern]
        if not matches or not Path(matches[0]).exists():
            raise ConfigError(f"{at}: recording '{raw}' does not exist (looked for {Path(pattern).resolve()})"
                              if not glob.has_magic(raw) else f"{at}: no recording matches '{raw}'")
        gt = _file(base, item["ground_truth"], f"{at}.ground_truth") if item.get("ground_truth") else None
        questions = _file(base, item["questions"], f"{at}.questions") if item.get("questions") else None
        for m in matches:
            p = Path(m).resolve()
            if " " in str(p):
                raise ConfigError(f"{at}: '{p}' has a space in its path, which make cannot handle; rename it")
            name = item.get("name") if len(matches) == 1 and item.get("name") else _safe_name(p.stem if p.is_file()
                                                                                              else p.name)
            out.append(Recording(str(name), path=p, ground_truth=gt, questions=questions))
    names = [r.name for r in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{where}: two recordings are named '{dup[0]}'; give one a 'name:'")
    return out


def _variants(items: Any, base: Path, where: str) -> list[Variant]:
    from daaam_cli.configuration import load_config

    if items is None:
        items = {"default": {}}
    if not isinstance(items, dict) or not items:
        raise ConfigError(f"{where}: 'variants' must be a mapping of name → {{config: FILE, set: [key=value]}}")
    out = []
    for name, body in items.items():
        at = f"{where}: variants.{name}"
        if not isinstance(name, str) or not _NAME.match(name):
            raise ConfigError(f"{at}: a variant name is letters, digits, '-', '_' and '.'")
        body = body or {}
        if not isinstance(body, dict):
            raise ConfigError(f"{at}: expected a mapping (config:, set:), found {body!r}")
        _unknown(at, set(body), ("config", "set"))
        config = _file(base, body["config"], f"{at}.config") if body.get("config") else None
        sets = body.get("set") or []
        if isinstance(sets, str):
            sets = [sets]
        if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
            raise ConfigError(f"{at}.set: expected a list of key.path=value")
        try:
            load_config(config, sets)  # unknown keys, wrong types: now, not in the middle of the sweep
        except ConfigError as exc:
            raise ConfigError(f"{at}: {exc}") from None
        out.append(Variant(name, config, tuple(sets)))
    return out


def load_sweep(path: Path) -> Sweep:
    """Read and check the whole sweep file."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"sweep file '{path}' does not exist")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ConfigError(f"sweep file '{path}' is not valid YAML{where}: "
                          f"{getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"sweep file '{path}': expected a mapping with 'recordings' and 'variants'")
    where = str(path)
    _unknown(where, set(doc), ("recordings", "variants", "stages", "evaluations", "resources"))
    base = path.resolve().parent
    stages = doc.get("stages") or list(STAGES)
    if not isinstance(stages, list) or not stages or any(s not in STAGES for s in stages) \
            or list(stages) != list(STAGES[:len(stages)]):
        raise ConfigError(f"{where}: 'stages' must be the first stages of the pipeline in order "
                          f"({', '.join(STAGES)}), found {stages!r}")
    evaluations = doc.get("evaluations", ["memory"]) or []
    if not isinstance(evaluations, list):
        raise ConfigError(f"{where}: 'evaluations' must be a list of {', '.join(EVALUATIONS)}")
    for e in evaluations:
        if e not in EVALUATIONS:
            close = difflib.get_close_matches(str(e), EVALUATIONS, n=1)
            raise ConfigError(f"{where}: unknown evaluation '{e}'" + (f"; did you mean '{close[0]}'?" if close else
                                                                       f"; known: {', '.join(EVALUATIONS)}"))
    if evaluations and "export" not in stages and "cluster" not in stages:
        raise ConfigError(f"{where}: evaluations need the scene graph: 'stages' must reach cluster")
    resources = doc.get("resources") or {"num_cpus": 1}
    if not isinstance(resources, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
                                                  for v in resources.values()):
        raise ConfigError(f"{where}: 'resources' must map Ray resource names to positive numbers, e.g. {{num_cpus: 1}}")
    _unknown(f"{where}: resources", set(resources), ("num_cpus", "num_gpus", "memory"))
    return Sweep(path.resolve(), tuple(_recordings(doc.get("recordings"), base, where)),
                 tuple(_variants(doc.get("variants"), base, where)), tuple(stages), tuple(evaluations),
                 {k: float(v) for k, v in resources.items()})
