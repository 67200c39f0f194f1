"""Ground-truth association: track id = the segment's ground-truth instance id.

For ablations and upper bounds with the simulator's oracle segmenter: it takes identity
errors of the tracker out of the measurement, so two glimpses of one object seconds apart
form one track (the BoT-SORT tracker drops a track after ``track_buffer`` frames unseen).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.errors import InputError
from daaam_cli.mapping.segment import Segment
from daaam_cli.mapping.track import TrackedSegment


@dataclass
class GroundTruthCounts:
    created: int = 0
    removed: int = 0


@dataclass
class GroundTruthTracker:
    """Per-frame step with the :class:`~daaam_cli.mapping.track.Tracker` interface."""

    stride: int = 4
    counts: GroundTruthCounts = field(default_factory=GroundTruthCounts)

    def __post_init__(self) -> None:
        self._seen: set[int] = set()

    def step(self, frame: RGBDFrame, segments: list[Segment]) -> list[TrackedSegment]:
        out = []
        K = frame.intrinsics
        T = np.asarray(frame.T_world_cam, dtype=np.float64)
        for seg in segments:
            if seg.gt_id is None:
                raise InputError("ground-truth association needs segments with ground-truth ids: use "
                                 "--segmenter oracle on a `daaam sim` recording, or map.tracker.association=botsort")
            vi, ui = np.nonzero(seg.mask[:: self.stride, :: self.stride])
            vi, ui = vi * self.stride, ui * self.stride
            z = frame.depth_m[vi, ui].astype(np.float64)
            ok = z > 0
            if ok.any():
                pc = np.stack([(ui[ok] - K.cx) / K.fx * z[ok], (vi[ok] - K.cy) / K.fy * z[ok], z[ok]], axis=1)
                centroid = np.median(pc @ T[:3, :3].T + T[:3, 3], axis=0)
            else:
                centroid = np.full(3, np.nan)
            new = int(seg.gt_id) not in self._seen
            if new:
                self._seen.add(int(seg.gt_id))
                self.counts.created += 1
            out.append(TrackedSegment(int(seg.gt_id), seg, centroid, new))
        return out
