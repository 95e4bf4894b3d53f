# A short scenario for the --ros test: regulation at p0 while a person who already stands in
# front of the left arm (x = 1.2 m, in the Kinect's view) reaches for the tool after 1.5 s.
# (8 s: the live pipeline on 2 cores can leave the arm slowed by stale data for a while; the
# return after the reach, which ends at 3.5 s, has 4.5 s).
name: test_reach_ros
description: The person stands by the arm from the start and reaches for the tool at 1.5 s.
duration: 8.0
seed: 7
task: {mode: regulation, position: [0.816, 0.656, 1.337], orientation: [0.0, 0.0, 0.0, 1.0]}
avoidance: true
people:
  - name: operator
    face: [0.816, 0.656]
    path:
      - {x: 1.2, y: 0.1, pause: 30.0}
    reach:
      - {arm: right, start: 1.5, ramp: 0.6, duration: 0.8, target: [0.816, 0.656, 1.337]}
cameras:
  - {name: kinect, width: 320, rate: 30.0}
