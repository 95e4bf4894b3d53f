# Suite scenario s07 (docs/evaluation.md): approach from the robot's LEFT at 0.8 m/s.
# Tests: an approach from the side the Kinect barely sees: at x = 1.0 m its view ends at |y| =
# 0.75 m, so the walking person is out of view until the reaching arm enters it. The person
# walks in along -y at x = 1.0 m, stops beside the tool (torso 0.15 m from it), reaches for
# the tool with the left hand (the one on the robot's side), withdraws and walks back out.
# Approach speed: 0.8 m/s. Without avoidance: the hand touches the tool.
# Reach timing: the arm rises over 1.20 s, so the hand closes on the robot no faster than the
# walking speed (test_eval checks it).
name: suite_left_0p8
description: >
  A person walks up from the robot's left (outside most of the Kinect's view) at 0.8 m/s,
  reaches for the tool with the left hand, withdraws and walks back out.
duration: 15.2
seed: 107
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  - name: visitor
    start_time: 0.5
    speed: 0.8
    acceleration: 1.2
    face: [0.816, 0.656]
    path:
      - {x: 1.0, y: 2.4}
      - {x: 1.0, y: 0.98, pause: 4.51}
      - {x: 1.0, y: 2.4}
    reach:
      - {arm: left, start: 3.342, ramp: 1.20, duration: 1.2, target: [0.87, 0.69, 1.351]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
