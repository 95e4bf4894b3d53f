"""The speed and separation monitor's own input: what surrounds the robot out to its range.

The potential fields (eq. 16-22) act within eta_lim / rho (0.6 m): cloud_filter's
``obstacles/points`` keeps only that, at 2 cm cells. The monitor (ISO/TS 15066, S1-S8) must
see a person at S_p + slowing margin, 1.3-1.4 m at the standard's 1.6 m/s, before they are
inside S_p, and the tracker should know their speed by then. So cloud_filter publishes a
second, coarse output beside the fields' points:

- the same body removal (the padded spheres or capsules of the cloud's stamp, Steps 1-6),
- points up to ``monitor_range`` from the padded body (instead of ``influence_range``),
- one point per cell of a coarse voxel grid (``monitor_voxel_size``, 5 cm: the tracker's own
  cell), capped at ``monitor_max_points``, the nearest to the body kept.

Its cost is one more pass of the body filter's compiled kernels (the box of the longer
range admits most of the room, the coarse grid groups it into a few thousand cells, only
those are classified), over at most ``MAX_INPUT`` points of the cloud: every k-th point in
image order, k = ceil(n / MAX_INPUT) (3 for a 320 x 240 cloud, 12 for a full 640 x 480
one, whose rows then shift by 4 pixels: a 5 cm cell at 3 m, about 9 x 9 pixels, still holds
about 7 samples). CPU per frame here on the benchmark's scene (a person, the floor, a wall
1.5 m behind the robot; 2000 cells kept of 9000): 1.7 ms at 640 x 480 with k = 12, 2.1 ms
with k = 6, 2.9 ms with k = 3. Its size is bounded by the cap: at most
``monitor_max_points`` x 12 bytes a frame (24 kB at 2000), against up to 48 kB for the
fields' 4000 points.
"""

from __future__ import annotations

import numpy as np

from dia10_avoidance.core.model.kinematics import RobotModel
from dia10_avoidance.core.perception.body_filter import BodyFilter, FilterResult
from dia10_avoidance.core.perception.body_geometry import BodyGeometry

MAX_INPUT = 20_000  # points of a cloud the monitor classifies at most (a stride beyond)


class MonitorCloud:
    """Body removal + ``monitor_range`` crop + coarse voxels + cap (the module docstring).

    It shares the fields' body geometry (:meth:`BodyFilter.geometry` of the cloud's stamp):
    ``apply`` takes that geometry and runs its own grid and cap."""

    def __init__(self, robot: RobotModel, method: str, sphere_spacing: float, padding: float,
                 monitor_range: float, voxel_size: float, max_points: int) -> None:
        self.range = float(monitor_range)
        self.filter = BodyFilter(robot, method, sphere_spacing, padding, monitor_range,
                                 voxel_size, max_points)

    def apply(self, points: np.ndarray, geometry: BodyGeometry) -> FilterResult:
        """The monitor's points of one cloud (k x 3, base frame) at the body ``geometry``
        (the padded elements of the fields' filter: the same method and padding), from every
        k-th point, k = ceil(n / MAX_INPUT)."""
        stride = -(-points.shape[0] // MAX_INPUT)
        if stride > 1:
            points = np.ascontiguousarray(points[::stride])
        return self.filter.apply(points, geometry)
