# The live demo of Experiment 1 (`make demo`, dia10-demo): the arm regulates the tool at
# p0 = [0.816, 0.656, 1.337] m, R0 = I, while a person walks up to it from the Kinect's side,
# stands in front of the tool, reaches toward it, and walks away again.
# Format: docs/scenarios.md (base frame, metres, seconds of scenario time).
#
# Geometry: the Kinect (2.25 m in front of the robot, facing it) sees depths from 0.8 m, so
# the person appears when nearer the robot than x = 1.45 m; standing at x = 1.15 m the torso
# is about 0.27 m from the tool; the reaching hand comes to about 0.17 m of the tool and,
# if the arm did not move, to 0.06 m of the upper arm (link 4).
people:
  - name: visitor
    start_time: 1.0             # s, stands out of the camera's range until then
    speed: 1.0                  # m/s
    acceleration: 1.0           # m/s^2
    face: [0.816, 0.656]        # faces the tool while standing
    path:
      - {x: 1.75, y: 0.42}
      - {x: 1.15, y: 0.42, pause: 6.0}
      - {x: 1.75, y: 0.42}
    reach:
      - arm: right              # the arm on the tool's side
        start: 4.0
        ramp: 1.0
        duration: 2.0
        target: [1.05, 0.66, 1.34]
