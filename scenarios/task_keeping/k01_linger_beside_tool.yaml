# Task-keeping scenario k01 (docs/evaluation.md): a person walks up from the front at
# 0.5 m/s (in the Kinect's view, between it and the tool), raises the right hand beside the
# tool and holds it still there for 6 s, 0.26 m from the nearest robot part (the robot at
# its start pose), then walks away. Tests the reaction in proportion: a
# still person at least 0.25 m from every robot part moves the tool by at most 5 cm.
name: keep_linger_beside_tool
description: >
  A person stands beside the tool with the hand raised and still, about 0.3 m from the
  arm, for 6 s, then leaves.
duration: 20.0
seed: 201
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
    face: [0.816, 0.656]
    path:
      - {x: 2.6, y: 0.3}
      - {x: 1.4, y: 0.3, pause: 9.0}
      - {x: 2.6, y: 0.3}
    reach:
      - {arm: right, start: 4.5, ramp: 2.5, duration: 6.0, target: [1.1, 0.45, 1.36]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
