"""The whole loop over DDS with real node processes: sim_camera -> depth_ingest -> cloud_filter
-> controller -> mock_robot -> joint_states (config/sim_cell.yaml), a person walking up to
the arm, reaching toward the tool and leaving.

What it shows, against the true geometry (the robot's collision capsules at the recorded
joint states, the person's capsules of the scenario at the same scenario time):

- the person approaching makes the commanded motion move the tool away from them (eq. 22:
  the steady offset is at most v_max / K_p = 0.35 / 70 = 5 mm; the test asks for 1 mm);
- the controller reports AVOIDING while the person is near, and every command is finite;
- the robot-person clearance stays above 20 mm (the reaching hand would come to about 60 mm
  of the upper arm if the arm stood still: a single Kinect in front sees the person's back,
  so the perceived obstacle is farther than the true one);
- after the person has left, the tool is back at p0 within 1 mm and R0 within 0.1 deg (over
  the last 0.5 s of the run). The run lasts RUN s of scenario time (3.4 s after they have
  gone) and then goes on until the tool has held p0 for 0.5 s, up to RETURN_BY s: with
  stale obstacle data the controller still repels from the last cloud, so on a loaded host
  a stalled pipeline delays the return (once 68 mm off at 13 s in a clean-clone run while
  the host's load average was 7-8). The time from which the tool stays at p0 is printed.
"""

from __future__ import annotations

from pathlib import Path
import time

import numpy as np
import pytest
import yaml

from dia10_avoidance.core.config.robot import DIA10_JOINTS
from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.body import CapsuleSet
from dia10_avoidance.sim.clearance import min_clearance, segment_distances
from dia10_avoidance.sim.people_description import crowd_from_list
from dia10_avoidance.tools.demo import DdsRecorder, rotation_angle

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]
SIM_CELL = ROOT / 'config' / 'sim_cell.yaml'
P0 = np.array([0.816, 0.656, 1.337])
NS = 1_000_000_000
PERSON = {
    'name': 'visitor', 'start_time': 0.5, 'speed': 1.0, 'face': [0.816, 0.656],
    'path': [{'x': 1.75, 'y': 0.42}, {'x': 1.15, 'y': 0.42, 'pause': 4.0},
             {'x': 1.75, 'y': 0.42}],
    'reach': [{'arm': 'right', 'start': 2.5, 'ramp': 0.7, 'duration': 1.5,
               'target': [1.05, 0.66, 1.34]}],
}
RUN = 13.0  # s of scenario time: the person is back at the start by 9.6 s
RETURN_BY = 25.0  # s of scenario time: the longest the run goes on for the tool's return


def test_person_approaching_the_tool_makes_the_arm_give_way_and_return(ros, robot, tmp_path):
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({'people': [PERSON]}))
    crowd = crowd_from_list([PERSON])
    leaves = crowd.end_time
    assert leaves < RUN - 2.0, leaves
    # Frames up to three periods late still go out (stamped with their capture time): on a
    # loaded machine, dropping every frame that takes over 33 ms can starve the pipeline
    # for seconds, and the controller keeps repelling from its last (stale) obstacles.
    profile = ros.profile({'sim_camera': {'scenario_file': str(scenario),
                                          'max_frame_time': 3.0}}, base=SIM_CELL)
    recorder = DdsRecorder(ros.domain, DIA10_JOINTS, 'forward_velocity_controller/commands')
    rec = recorder.rec
    try:
        procs = [ros.start(node, params_file=profile) for node in
                 ('mock_robot', 'controller', 'cloud_filter', 'depth_ingest')]
        # The scenario clock starts with the camera's first frame: start the camera once
        # the recording sees the robot, so the approach is recorded from its start.
        _wait(lambda: bool(rec.joints), 90.0, 'joint_states at the recorder')
        procs.append(ros.start('sim_camera', params_file=profile))
        _wait(lambda: rec.start_ns is not None, 90.0, 'the first camera frame')
        _wait(lambda: rec.joints and rec.scenario_time(rec.joints[-1][0]) > RUN, 60.0,
              f'{RUN} s of the scenario')
        checked = [0.0]  # wall time of the last check: at most 5 a second (FK in this process)

        def returned() -> bool:
            if time.monotonic() - checked[0] < 0.2:
                return False
            checked[0] = time.monotonic()
            return (_back_at_p0(robot, rec)
                    or rec.scenario_time(rec.joints[-1][0]) > RETURN_BY)

        _wait(returned, 60.0, f'the tool back at p0, or {RETURN_BY} s of the scenario')
        assert all(p.alive() for p in procs), [p.output()[-2000:] for p in procs
                                               if not p.alive()]
    finally:
        recorder.close()

    t = np.array([rec.scenario_time(s) for s, _ in rec.joints])
    qs = np.array([q for _, q in rec.joints])
    keep = t >= 0.0
    t, qs = t[keep], qs[keep]
    q = robot.neutral()
    index = robot.joint_index(DIA10_JOINTS)
    tool = np.zeros((t.size, 3))
    angle = np.zeros(t.size)
    clearance = np.zeros(t.size)
    away = np.zeros(t.size)  # tool displacement from p0 along "away from the person"
    gap = np.zeros(t.size)
    for k in range(t.size):
        q[index] = qs[k]
        state = robot.compute(q, jacobians=False)
        tool[k] = state.tool_position
        angle[k] = rotation_angle(np.eye(3), state.tool_rotation)
        people = crowd.capsules(float(t[k]))
        a, b, radii = robot.shape_segments(q, state)
        clearance[k] = min_clearance(CapsuleSet(a, b, radii), people).distance
        d, s, _ = segment_distances(tool[k][None], tool[k][None], people.a, people.b)
        j = int(np.argmin(d[0] - people.radii))
        gap[k] = d[0, j] - people.radii[j]
        nearest = people.a[j] + s[0, j] * (people.b[j] - people.a[j])
        direction = (tool[k] - nearest) / np.linalg.norm(tool[k] - nearest)
        away[k] = float(np.dot(tool[k] - P0, direction))

    near = gap < 0.3  # the reach brings the hand to ~0.17 m of the tool
    after = t > leaves + 1.5
    off = np.linalg.norm(tool - P0, axis=1) >= 1e-3
    returned = t[np.flatnonzero(off)[-1] + 1] if off[-1] == 0 and off.any() else np.nan
    print(f'measured: tool gives way {1e3 * away[near].max():.2f} mm, min clearance '
          f'{1e3 * clearance.min():.1f} mm at {t[int(np.argmin(clearance))]:.2f} s, tool-person '
          f'{1e3 * gap.min():.0f} mm, error after leaving (max, last 0.5 s) '
          f'{1e3 * np.linalg.norm(tool[after] - P0, axis=1).max():.4f} mm, '
          f'{1e3 * np.linalg.norm(tool[t > t[-1] - 0.5] - P0, axis=1).max():.4f} mm; '
          f'back within 1 mm from {returned:.2f} s (the person gone at {leaves:.2f} s); run '
          f'{t[-1]:.1f} s')
    assert near.any() and (t[near].max() - t[near].min()) > 1.0
    # Before the person arrives the tool holds p0.
    before = t < 1.0
    assert np.linalg.norm(tool[before] - P0, axis=1).max() < 1e-3
    # The tool gives way: its displacement from p0 points away from the person.
    # config/sim_cell.yaml turns on the yielding reference (core/control/yielding.py): the tool
    # gives way by centimetres, bounded by o_max + v_max / K_p = 0.1 + 0.005 m (plus tracking lag).
    assert away[near].max() > 0.02, (away[near].max(), np.linalg.norm(tool - P0, axis=1).max())
    assert away[near].max() < 0.1 + 0.005 + 0.02
    # Clearance from the true geometry stays above the threshold.
    assert clearance.min() > 0.02, (clearance.min(), t[int(np.argmin(clearance))])
    # The controller saw the person (AVOIDING) while they were near; commands are finite.
    statuses = [(rec.scenario_time(s), c) for s, c in rec.status]
    avoiding = [ts for ts, c in statuses if c == ControllerStatus.AVOIDING]
    assert avoiding and t[near].min() - 0.5 <= min(avoiding) <= t[near].max()
    u = np.array([c for _, c in rec.commands])
    assert u.size and np.isfinite(u).all() and np.abs(u).max() < 3.0
    # After the person has left the tool is back at p0, R0.
    end = t > t[-1] - 0.5
    assert t[-1] > leaves + 2.5 and end.sum() > 10
    assert np.linalg.norm(tool[end] - P0, axis=1).max() < 1e-3
    assert np.degrees(angle[end]).max() < 0.1


def _back_at_p0(robot, rec, hold: float = 0.5, tolerance: float = 1e-3) -> bool:
    """Whether the joint states of the last ``hold`` s of scenario time put the tool within
    ``tolerance`` m of p0 (the recorder's newest samples, after at least ``hold`` s)."""
    with rec.lock:
        samples = list(rec.joints[-2000:])
    if not samples:
        return False
    last = rec.scenario_time(samples[-1][0])
    recent = [qs for s, qs in samples if rec.scenario_time(s) > last - hold]
    if len(recent) == len(samples):  # not yet ``hold`` s of samples
        return False
    q = robot.neutral()
    index = robot.joint_index(DIA10_JOINTS)
    for qs in recent[::10]:
        q[index] = qs
        if np.linalg.norm(robot.compute(q, jacobians=False).tool_position - P0) >= tolerance:
            return False
    return True


def _wait(predicate, timeout: float, what: str) -> None:
    from ros_harness import wait_until

    wait_until(predicate, timeout, what)
