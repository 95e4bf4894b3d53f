# Task-keeping scenario k03 (docs/evaluation.md): a person walks up from the front at
# 0.2 m/s (a slow creep) toward the wrist, raises the right hand slowly (in the Kinect's view) to about 0.27 m from
# the wrist and holds it still for 5 s, then withdraws and leaves. Tests the reaction in
# proportion to a slow approach and the dead band once the hand is still.
name: keep_creep_to_wrist
description: >
  A person creeps up at 0.2 m/s, holds the hand still near the wrist for 5 s, and leaves.
duration: 26.0
seed: 203
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  - name: visitor
    start_time: 0.5
    speed: 0.2
    acceleration: 0.5
    turn_rate: 1.5
    face: [0.816, 0.656]
    path:
      - {x: 2.1, y: 0.3}
      - {x: 1.4, y: 0.3, pause: 10.0}
      - {x: 2.1, y: 0.3}
    reach:
      - {arm: right, start: 5.0, ramp: 4.0, duration: 5.0, target: [1.1, 0.45, 1.22]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
