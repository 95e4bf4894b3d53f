# Experiment 1 of the paper (section VI): regulate the tool pose at p0 = [0.816, 0.656,
# 1.337] m, R0 = I, while a person walks toward the arm, reaches for the tool, and walks
# away. dia10-experiment runs it with and without avoidance (avoidance: false).
name: exp1_regulation
description: >
  Regulation at p0 with R0 = I while a person walks up to the left arm from the robot's
  right, reaches for the tool with the right hand, and walks away again.
duration: 20.0
seed: 1
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: regulation
  position: [0.816, 0.656, 1.337]
  orientation: [0.0, 0.0, 0.0, 1.0]
avoidance: {links: true, end_effector: true}
people:
  # Walks in from the robot's right, across the Kinect's view at x = 1.2 m (1.05 m from the
  # camera, inside its range), stops in front of the left arm off the camera-to-tool line
  # (so the reaching arm is seen, not hidden behind the body), reaches for the tool with
  # the right hand, lowers it and walks back out of view.
  - name: operator
    start_time: 1.0
    speed: 1.0
    face: [0.816, 0.656]
    path:
      - {x: 1.2, y: -2.0}
      - {x: 1.2, y: 0.1, pause: 6.0}
      - {x: 1.2, y: -2.0}
    reach:
      - arm: right
        start: 5.0
        ramp: 0.8
        duration: 2.0
        target: [0.816, 0.656, 1.337]
cameras:
  - name: kinect
    width: 320
    rate: 30.0
    position: [2.25, 0.0, 0.96]
    rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
