# The scenario of bags/exp1_sim (docs/bags.md, "The shipped bag"): Experiment 1 of the
# paper, the tool regulated at p0 = [0.816, 0.656, 1.337] m, R0 = I, while a person walks up
# from the Kinect's side, stands in front of the tool, reaches toward it and walks away.
# Format: docs/scenarios.md. Scenario time 0 is sim_camera's first frame (recorded on
# /sim_camera/scenario_start).
people:
  - name: visitor
    start_time: 0.8             # s, out of the camera's range (nearer than 0.8 m) until then
    speed: 1.0
    face: [0.816, 0.656]
    path:
      - {x: 1.75, y: 0.42}
      - {x: 1.15, y: 0.42, pause: 3.0}
      - {x: 1.75, y: 0.42}
    reach:
      - arm: right
        start: 2.6
        ramp: 0.6
        duration: 1.0
        target: [1.05, 0.66, 1.34]
