# Suite scenario s06 (docs/evaluation.md): approach from the robot's RIGHT at 0.5 m/s,
# reaching for a LINK. Tests: the null-space link repulsion (eq. 14-17), not only the end
# effector. The person walks in along +y at x = 1.05 m, across the Kinect's view (seen all the
# way), stops in front of the left arm and reaches with the right hand for the middle of the
# forearm (link 4, 0.29 m below and inside the tool), holds, withdraws and walks back out.
# Approach speed: 0.5 m/s. Without avoidance: the hand touches link 4.
# Reach timing: the arm rises over 1.79 s, so the hand closes on the robot no faster than the
# walking speed (test_eval checks it).
name: suite_right_0p5_link
description: >
  A person walks up from the robot's right at 0.5 m/s, reaches for the forearm (link 4),
  withdraws and walks back out.
duration: 19.2
seed: 106
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  - name: visitor
    start_time: 0.5
    speed: 0.5
    acceleration: 1.0
    turn_rate: 1.5
    face: [0.668, 0.516]
    path:
      - {x: 1.05, y: -1.8}
      - {x: 1.05, y: 0.36, pause: 5.97}
      - {x: 1.05, y: -1.8}
    reach:
      - {arm: right, start: 5.720, ramp: 1.79, duration: 1.5, target: [0.733, 0.52, 1.147]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
