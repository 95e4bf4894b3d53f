# Suite scenario s11 (docs/evaluation.md): TWO PEOPLE at once. Tests: several obstacles in the
# field of view (two clusters for the tracker, two sources of repulsion that may pull in
# different directions). An operator hurries in from the robot's right at 1.0 m/s and reaches
# for the forearm (link 4); a visitor comes from the front at 0.5 m/s, stops 0.55 m beside the
# operator and reaches for the tool with the left hand while the operator still holds. The
# operator withdraws and leaves first, the visitor last.
# Approach speed: 1.0 m/s (the faster of the two). Without avoidance: both hands touch the
# arm.
# Reach timing: the arm rises over 0.93 and 1.91 s, so the hand closes on the robot no faster
# than the walking speed (test_eval checks it).
name: suite_two_people
description: >
  Two people: one from the right at 1.0 m/s reaching for the forearm, one from the front at
  0.5 m/s reaching for the tool at the same time; both withdraw and leave.
duration: 18.4
seed: 111
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  - name: operator
    start_time: 0.5
    speed: 1.0
    acceleration: 1.5
    face: [0.668, 0.516]
    path:
      - {x: 1.05, y: -1.8}
      - {x: 1.05, y: 0.3, pause: 5.36}
      - {x: 1.05, y: -1.8}
    reach:
      - {arm: right, start: 3.667, ramp: 0.93, duration: 2.6, target: [0.734, 0.51, 1.145]}
  - name: visitor
    start_time: 0.407
    speed: 0.5
    acceleration: 1.0
    turn_rate: 1.5
    face: [0.816, 0.656]
    path:
      - {x: 2.6, y: 0.85}
      - {x: 1.12, y: 0.85, pause: 6.93}
      - {x: 2.6, y: 0.85}
    reach:
      - {arm: left, start: 4.267, ramp: 1.91, duration: 1.2, target: [0.879, 0.66, 1.351]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
