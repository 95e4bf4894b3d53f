# Suite scenario s14 (docs/evaluation.md): TWO CAMERAS, the person of s13.
# Tests: a person the Kinect cannot see where it matters: the person walks in along -y behind
# the robot's left shoulder (x = -0.35 m), stops there (torso 0.44 m from the torso column),
# and reaches from behind for the upper arm (link 3; the hand touches its far side). The
# reaching forearm and hand are behind the arm as seen from the Kinect 2.6 m in front (and
# what is near the arm is removed by the body filter): at the deepest reach the filtered cloud
# holds about 35 points of that forearm, against 170-660 each of the head, torso, other arm
# and legs, which stay in view. Withdraws and walks back out.
# Approach speed: 0.5 m/s. Without avoidance: the hand touches the shoulder links. A second
# Kinect on the robot's left (0, 2.3, 1.5) m, looking along -y and 17 deg down, sees behind
# the robot (about twice the points of the person, about 200 of the reaching forearm at the
# deepest reach); the two clouds are fused (cloud_filter's fusion, docs/perception.md).
# Reach timing: the arm rises over 2.24 s, so the hand closes on the robot no faster than the
# walking speed (test_eval checks it).
name: suite_two_cameras
description: >
  The hidden person of s13 with a second Kinect on the robot's left that sees behind the
  robot.
duration: 18.9
seed: 114
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  - name: technician
    start_time: 0.5
    speed: 0.5
    acceleration: 1.0
    turn_rate: 1.5
    face: [0.4, 0.22]
    path:
      - {x: -0.4, y: 2.0}
      - {x: -0.35, y: 0.45, pause: 6.87}
      - {x: -0.4, y: 2.0}
    reach:
      - {arm: right, start: 4.502, ramp: 2.24, duration: 1.5, target: [0.307, 0.224, 1.147]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
  # on the robot's left, 2.3 m out, 1.5 m high, looking along -y and 17 deg down
  - {name: kinect_left, width: 320, rate: 30.0, phase: 0.0167, position: [0.0, 2.3, 1.5],
     rpy: [-1.8707963267948966, 0.0, 3.141592653589793]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
