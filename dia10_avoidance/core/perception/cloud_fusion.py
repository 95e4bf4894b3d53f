"""Fusing the filtered clouds of several cameras (the paper's remedy for occlusion, V-B).

Each camera's cloud is body-filtered at its own stamp (so each camera's view of the robot
is removed at the pose it saw). When a cloud of one input arrives, the newest filtered
cloud of every other input is fused with it if their stamps differ by at most
``max_age`` (older views are left out: a person moves ~0.2 m in 0.1 s). The fused set
is then filtered again at the arriving cloud's pose (voxel merge of overlapping views,
influence crop and count cap) by the caller, and stamped with ``oldest_ns``, the capture of
its oldest input, so that its age is never understated.
"""

from __future__ import annotations

import numpy as np


class CloudFusion:
    def __init__(self, sources: int, max_age_ns: int) -> None:
        self.sources = int(sources)
        self.max_age_ns = int(max_age_ns)
        self._latest: dict[int, tuple[int, np.ndarray]] = {}
        self.oldest_ns = 0  # the oldest stamp among the clouds of the last update

    def update(self, source: int, stamp_ns: int, points: np.ndarray) -> list[np.ndarray]:
        """Store ``source``'s newest filtered points; return the other inputs' fresh ones."""
        if not 0 <= source < self.sources:
            raise ValueError(f'source {source} not in [0, {self.sources})')
        self._latest[source] = (int(stamp_ns), points)
        fused = [(stamp, p) for s, (stamp, p) in sorted(self._latest.items())
                 if s != source and abs(stamp_ns - stamp) <= self.max_age_ns and len(p)]
        self.oldest_ns = min([int(stamp_ns)] + [stamp for stamp, _ in fused])
        return [p for _, p in fused]
