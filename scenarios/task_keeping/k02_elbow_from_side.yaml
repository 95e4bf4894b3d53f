# Task-keeping scenario k02 (docs/evaluation.md): a person walks in from the robot's right
# at 0.5 m/s across the Kinect's view and reaches with the right hand for the elbow (the
# end of link 3, where the upper arm meets the forearm), holds 2 s, withdraws and leaves.
# Tests the posture: the evasion moves the arm in the null space; after the person has
# gone it must come back near q0, clear of the joint limits.
name: keep_elbow_from_side
description: >
  A person reaches for the elbow from the robot's right, holds, withdraws and leaves.
duration: 20.0
seed: 202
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
    face: [0.519, 0.376]
    path:
      - {x: 0.95, y: -1.8}
      - {x: 0.95, y: 0.05, pause: 6.5}
      - {x: 0.95, y: -1.8}
    reach:
      - {arm: right, start: 5.0, ramp: 1.8, duration: 2.0, target: [0.56, 0.37, 1.03]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
