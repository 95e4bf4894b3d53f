# Suite scenario s12 (docs/evaluation.md): a person STANDING IN THE PATH of Experiment 2.
# Tests: a task that has to go on around a person: the tool draws Experiment 2's 0.2 m
# rectangle in the plane x = 0.816 m (docs/experiments.md) while a person walks up from the
# robot's right at 0.5 m/s, stands with the torso 0.13 m from the rectangle's plane and holds
# the right hand on its third corner (0.83, 0.756, 1.437) for 5 s, right where the tool is
# going, then withdraws and walks away. Time to finish shows what the wait costs.
# Approach speed: 0.5 m/s. Without avoidance: the tool runs into the hand.
# Reach timing: the arm rises over 1.31 s, so the hand closes on the robot no faster than the
# walking speed (test_eval checks it).
name: suite_exp2_in_path
description: >
  Experiment 2's rectangle while a person stands beside it and holds a hand on its third
  corner for 5 s, then withdraws and leaves.
duration: 23.2
seed: 112
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: waypoints
  orientation: [0.0, 0.0, 0.0, 1.0]
  waypoints:                       # Experiment 2's rectangle (scenarios/exp2_waypoints.yaml)
    - [0.816, 0.556, 1.237]
    - [0.816, 0.756, 1.237]
    - [0.816, 0.756, 1.437]
    - [0.816, 0.556, 1.437]
    - [0.816, 0.556, 1.237]
  loop: false
avoidance: {links: true, end_effector: true}
people:
  - name: operator
    start_time: 0.5
    speed: 0.5
    acceleration: 1.0
    turn_rate: 1.5
    face: [0.83, 0.756]
    path:
      - {x: 1.12, y: -1.6}
      - {x: 1.12, y: 0.6, pause: 8.41}
      - {x: 1.12, y: -1.6}
    reach:
      - {arm: right, start: 5.700, ramp: 1.31, duration: 5, target: [0.83, 0.756, 1.437]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
