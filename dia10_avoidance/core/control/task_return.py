"""The return to the task after a stop: the task's own plan, at a pace set by who is near.

After a stop (protective stop, stale data, pause) the reference restarts from the measured
pose at rest toward the task's own target: the regulation goal, or the way-point it was
approaching, the schedule resumed there (references.py ``restart``). That first segment is
the return; it is paced by the cell:

- while nothing is within the fields' range and the monitor does not slow the arm
  (speed factor 1) for ``hold`` s, the return follows the return limits (references.py
  ``return_limits``, R1: e.g. 0.4 m/s, 1 m/s^2), so it lasts T_r of (R1) whatever the task's
  own path speed;
- otherwise the task's own limits, as before any stop (a person still near the arm does not
  see it come back faster than the task moves).

A change of pace re-plans the rest of the segment from the reference state (continuous
position, velocity and acceleration, ``repace``). The return ends with its segment.
"""

from __future__ import annotations

from dia10_avoidance.core.control.references import PathLimits, ReferenceGenerator


class TaskReturn:
    """The pace of the return segment (the module docstring), stepped once per cycle."""

    def __init__(self, task: PathLimits, fast: PathLimits, hold: float = 0.5) -> None:
        self.task = task
        self.fast = fast
        self.hold = float(hold)
        self._segment = None  # the return segment being paced (None: not returning)
        self._fast = False
        self._clear_for = 0.0

    @property
    def returning(self) -> bool:
        return self._segment is not None

    def restarted(self, reference: ReferenceGenerator) -> None:
        """The reference has just restarted (at the task's limits): pace its segment."""
        self._segment = reference.segment
        self._fast = False
        self._clear_for = 0.0

    def step(self, reference: ReferenceGenerator, tau: float, clear: bool, dt: float) -> None:
        """``clear``: nothing within the fields' range and the speed factor is 1."""
        if self._segment is None:
            return
        if reference.segment is not self._segment:  # it ended or was replaced
            self._segment = None
            return
        self._clear_for = self._clear_for + dt if clear else 0.0
        fast = self._clear_for >= self.hold
        if fast != self._fast:
            reference.repace(self.fast if fast else self.task, tau)
            self._fast = fast
            self._segment = reference.segment
