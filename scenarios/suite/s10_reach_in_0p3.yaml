# Suite scenario s10 (docs/evaluation.md): a person REACHING INTO THE WORKSPACE, walking at
# 0.3 m/s. Tests: an arm that enters the cell while the body stays at its edge: the person
# strolls up from the right, stops at the edge of the cell (x = 1.22 m, torso 0.38 m from the
# arm) and reaches slowly (1 s ramp) past the forearm for a point between the robot's torso
# and the tool (0.55, 0.52, 1.22), holds it 2 s, withdraws and walks back out.
# Approach speed: 0.3 m/s (walking), the hand at about 0.5 m/s. Without avoidance: the
# reaching forearm passes through link 4 and the tool's wrist.
# Reach timing: the arm rises over 4.50 s, so the hand closes on the robot no faster than the
# walking speed (test_eval checks it).
name: suite_reach_in_0p3
description: >
  A person strolls up at 0.3 m/s, stops at the edge of the cell and reaches deep into the
  workspace past the forearm, holds, withdraws and walks back out.
duration: 25.0
seed: 110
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
    face: [0.55, 0.52]
    path:
      - {x: 1.3, y: -0.9}
      - {x: 1.22, y: 0.22, pause: 11.89}
      - {x: 1.3, y: -0.9}
    reach:
      - {arm: right, start: 5.018, ramp: 4.50, duration: 2, target: [0.55, 0.52, 1.22]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
