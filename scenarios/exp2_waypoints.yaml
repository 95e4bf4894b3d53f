# Experiment 2 of the paper (section VI): the tool visits four way-points drawing a 0.2 m
# square in the plane x = 0.816 m around p0 (and closes it), with the constant orientation
# R0 = I, while a person comes up to the arm twice, reaching toward the square, and leaves.
# dia10-experiment runs it with and without avoidance (avoidance: false).
name: exp2_waypoints
description: >
  Way-point tracking of a rectangle in the plane x = 0.816 m at constant orientation while a
  person approaches the left arm from the robot's right, reaches toward the rectangle, steps
  back, approaches and reaches again, and walks away.
duration: 26.0
seed: 2
profile: package://dia10_avoidance/config/dia10.yaml
task:
  mode: waypoints
  orientation: [0.0, 0.0, 0.0, 1.0]
  waypoints:                       # the corners of config/dia10.yaml's reference.waypoints
    - [0.816, 0.556, 1.237]
    - [0.816, 0.756, 1.237]
    - [0.816, 0.756, 1.437]
    - [0.816, 0.556, 1.437]
    - [0.816, 0.556, 1.237]        # back to the first corner: the rectangle is closed
  loop: false
avoidance: {links: true, end_effector: true}
people:
  # The same visible approach as Experiment 1 (x = 1.2 m, inside the Kinect's range and
  # field of view, off the camera-to-tool line), twice.
  - name: operator
    start_time: 1.0
    speed: 1.0
    face: [0.816, 0.656]
    path:
      - {x: 1.2, y: -2.0}
      - {x: 1.2, y: 0.1, pause: 3.0}
      - {x: 1.2, y: -0.5, pause: 1.5}
      - {x: 1.2, y: 0.1, pause: 3.0}
      - {x: 1.2, y: -2.0}
    reach:
      - {arm: right, start: 4.4, ramp: 0.6, duration: 1.4, target: [0.816, 0.656, 1.337]}
      - {arm: right, start: 14.1, ramp: 0.6, duration: 1.4, target: [0.816, 0.656, 1.337]}
cameras:
  - name: kinect
    width: 320
    rate: 30.0
    position: [2.25, 0.0, 0.96]
    rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]
room: {floor: true, back_wall: true, back_wall_x: -1.5}
pipeline: {latency: -1.0}
metrics: {settle_position: 0.005, settle_orientation: 0.01, leave_clearance: 0.6}
