"""The obstacle sets the controller's cloud thread builds: each cloud grouped and indexed
(obstacles.py), with the monitor's index and the tracked velocities where the monitor (SSM)
or the escape is on. Only this touches the tracker; the control cycle reads the frozen
``ObstacleMotion`` of a set."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.safety.reach_over import ReachOver
from dia10_avoidance.core.safety.tracking import ObstacleTracker


class ObstacleIntake:
    """``observe`` and ``observe_monitor`` of :class:`.controller.ReactiveController`."""

    def __init__(self, cfg: ControllerConfig, tracker: ObstacleTracker | None,
                 separation_tree: bool, monitor_input: bool) -> None:
        self.cfg = cfg
        self.tracker = tracker
        self.separation_tree = separation_tree  # the monitor's own index (SSM on)
        self.monitor_input = monitor_input
        self.reach_over: ReachOver | None = None  # set with the seen volume (R1)

    def observe(self, points: np.ndarray, t: float,
                pause: Callable[[], None] | None = None) -> ObstacleSet:
        """The obstacle set of one cloud (k x 3 points, base frame, m) captured at ``t``
        (s, the clock of the controller's step: the camera's stamp, not the arrival): grouped and
        indexed (obstacles.py) and, without ``monitor_input``, when escape or SSM is on, with
        the monitor's index and the tracked velocities (``motion``). Call it from one
        thread, once per cloud, in time order (a stamp that goes back restarts the tracker;
        the same stamp again keeps its motion). ``pause`` is called between the pieces of
        the work (the node lets its control loop run there)."""
        obs = self.cfg.obstacles
        built = ObstacleSet.build(points, t, obs.cluster_tolerance, obs.max_obstacles, pause,
                                  obs.min_points)
        if self.monitor_input:
            return built
        return self._monitored(built, points, t, pause)

    def observe_monitor(self, points: np.ndarray, t: float,
                        pause: Callable[[], None] | None = None) -> ObstacleSet:
        """With ``monitor_input``: the set of one cloud of the monitor's input (out to
        ``ssm.monitor_range``, core/perception/monitor_cloud.py) for the monitor and the
        tracker, which then see the whole range while the fields keep theirs. Same calling
        rules as :meth:`observe` (its own thread order, its own stamps)."""
        obs = self.cfg.obstacles
        built = ObstacleSet.build(points, t, obs.cluster_tolerance, obs.max_obstacles, pause,
                                  obs.min_points)
        return self._monitored(built, points, t, pause)

    def _monitored(self, built: ObstacleSet, points: np.ndarray, t: float,
                   pause: Callable[[], None] | None) -> ObstacleSet:
        """``built`` with the monitor's index and the tracked velocities, as they are on."""
        if self.separation_tree:
            # the monitor's own index: every point of the groups it counts (not noise), for
            # one nearest-point query per cycle over its longer range
            kept = [o.points for o in built.obstacles
                    if o.points.shape[0] >= self.cfg.ssm.min_points]
            if kept:
                if pause is not None:
                    pause()
                monitored = np.vstack(kept)
                tree = cKDTree(monitored, balanced_tree=False, compact_nodes=False)
                built = replace(built, separation_tree=tree)
                if self.reach_over is not None:  # where bodies leave the view (R1)
                    if pause is not None:
                        pause()
                    built = replace(built, reach_over_tree=self.reach_over.tree(monitored))
        if self.tracker is None:
            return built
        if pause is not None:
            pause()
        if self.tracker.time is not None and float(t) <= self.tracker.time:
            # A fused cloud carries its oldest input's stamp, which can be the previous
            # cloud's or older (another camera's newest frame lost): no new measurement, the
            # motion is kept. A stamp further back than obstacle_timeout is a restart.
            if self.tracker.time - float(t) <= self.cfg.safety.obstacle_timeout:
                return replace(built, motion=self.tracker.motion)
            self.tracker.reset()
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        self.tracker.update(pts, float(t))
        return replace(built, motion=self.tracker.motion)
