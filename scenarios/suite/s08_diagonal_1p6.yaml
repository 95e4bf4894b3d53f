# Suite scenario s08 (docs/evaluation.md): DIAGONAL approach from the front right at 1.6 m/s.
# Tests: a fast approach at 45 degrees (neither along nor across the camera axis), with the
# person in the Kinect's view for the last 0.9 m of the walk. The person stops with the torso
# 0.1 m from the tool, reaches for it quickly (0.5 s ramp), withdraws and walks back the way
# they came. Approach speed: 1.6 m/s. Without avoidance: the hand touches the tool.
# Reach timing: the arm rises over 0.58 s, so the hand closes on the robot no faster than the
# walking speed (test_eval checks it).
name: suite_diagonal_1p6
description: >
  A person hurries up to the tool diagonally from the front right at 1.6 m/s, reaches for it,
  withdraws and walks back.
duration: 12.2
seed: 108
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  - name: visitor
    start_time: 0.5
    speed: 1.6
    acceleration: 2.5
    face: [0.816, 0.656]
    path:
      - {x: 2.5, y: -1.3}
      - {x: 1.08, y: 0.42, pause: 3.07}
      - {x: 2.5, y: -1.3}
    reach:
      - {arm: right, start: 2.934, ramp: 0.58, duration: 1, target: [0.878, 0.643, 1.352]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
