# Suite scenario s01 (docs/evaluation.md): approach from the FRONT at 0.3 m/s.
# Tests: how the avoidance copes with the walking speed when the person comes straight at the
# tool from the camera's side (the speed sweep s01-s05 differs only in speed, acceleration and
# timing). The person walks in along -x beside the Kinect, left of the camera-to-tool line
# (y = 0.85 m), decelerating at 0.8 m/s^2; the Kinect sees nothing nearer than 0.8 m, so the
# person appears at x = 1.45 m. They stop with the torso 0.15 m from the arm (if the arm
# did not move), reach for the tool with the left hand, the arm in the Kinect's view (the hand
# ends 2 cm inside the tool's surface if the arm stays), withdraw and walk back out.
# Approach speed: 0.3 m/s (walking). Without avoidance: the hand touches the tool.
# Reach timing: the arm rises over 2.95 s, so the hand closes on the robot no faster than the
# walking speed (test_eval checks it).
name: suite_front_0p3
description: >
  A person walks up to the tool from the front at 0.3 m/s, reaches for it with the left
  hand, withdraws and walks back out.
duration: 24.7
seed: 101
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  - name: visitor
    start_time: 0.5
    speed: 0.3
    acceleration: 0.8
    turn_rate: 1.5
    face: [0.816, 0.656]
    path:
      - {x: 2.6, y: 0.85}
      - {x: 1.12, y: 0.85, pause: 8.01}
      - {x: 2.6, y: 0.85}
    reach:
      - {arm: left, start: 6.208, ramp: 2.95, duration: 1.2, target: [0.879, 0.66, 1.352]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
