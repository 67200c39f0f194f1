"""Process-wide runtime settings shared by every stage."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc


@dataclass
class RuntimeConfig:
    """Process-wide settings. Threads: the CLI runs OpenMP (open3d), OpenBLAS and MKL with one
    thread unless OMP_NUM_THREADS / OPENBLAS_NUM_THREADS / MKL_NUM_THREADS are set (they must be
    set before those libraries load); torch threads are `describe.describer.torch_threads` and
    `describe.embedder.torch_threads`."""

    seed: int = field(default=0, metadata=doc("Seed for any randomised algorithm."))
    workers: int = field(default=0, metadata=doc(
        "Cores a run may use: 1 does all the work in one thread of one process (ingest reads and writes "
        "in turn, the text embedder loads where it embeds, describe reads and detects between windows, "
        "the map prepares each frame itself); 2 overlaps those on a second core (the same artifacts, "
        "byte for byte); 0 = one per core the process may use, at most 2. map.workers, when set, "
        "overrides it for the map.", affects_results=False))
