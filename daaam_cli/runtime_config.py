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
