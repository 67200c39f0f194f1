"""Process-wide runtime settings shared by every stage."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.configuration import doc


@dataclass
class RuntimeConfig:
    """Threads and caches."""

    num_threads: int = field(default=1, metadata=doc(
        "Threads for torch, BLAS and HiGHS. 1 is fastest for per-frame work on small machines."))
    seed: int = field(default=0, metadata=doc("Seed for any randomised algorithm."))
