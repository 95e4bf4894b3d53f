# Suite scenario s09 (docs/evaluation.md): a HAND FROM ABOVE, the person walking at 0.5 m/s.
# Tests: an approach of the tool from above (the escape's head-on side for a hand coming down
# is horizontal, docs/escape_and_ssm.md E7). The person walks in from the robot's right at x =
# 1.2 m (in view), raising the straight right arm toward the shelf over the cell while still 1
# m away (the hand goes up out of the Kinect's view, above z ~ 1.6 m), stops in front of the
# tool with the arm up, and brings the hand straight down onto the tool from above (a second
# reach that rises as the first falls, people.py P4: 0.66 m in 1.2 s, the hand at 0.55 m/s on
# average, 0.83 m/s at most; it ends 2 cm inside the tool's surface if the arm stays), then
# lowers the arm and walks back out. Approach speed: 0.5 m/s (walking). Without avoidance: the
# hand lands on the tool.
# Reach timing: the arm rises over 3.78 and 3.78 s, so the hand closes on the robot no faster
# than the walking speed (test_eval checks it).
name: suite_hand_above_0p5
description: >
  A person walks up at 0.5 m/s, raises the right arm over the tool, brings the hand down
  onto the tool from above, then lowers the arm and walks back out.
duration: 23.7
seed: 109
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
      - {x: 1.2, y: -1.6}
      - {x: 1.2, y: 0.48, pause: 10.84}
      - {x: 1.2, y: -1.6}
    reach:
      - {arm: right, start: 3.000, ramp: 3.78, duration: 1.56, target: [0.75, 0.72, 2.45]}
      - {arm: right, start: 8.339, ramp: 3.78, duration: 0.5, target: [0.827, 0.66, 1.401]}
cameras:
  - {name: kinect, width: 320, rate: 30.0, position: [2.25, 0.0, 0.96],
     rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]}
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
