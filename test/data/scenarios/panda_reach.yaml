# A person steps up to the panda's tool and reaches for it, then steps back
# (docs/robots.md). They stand 0.3 m to the side of the line from the Kinect to the tool
# (on that line their own back hides the reaching hand from the camera). The profile (the
# full safety chain): test/data/profiles/panda_sim.yaml.
name: panda_reach
description: A person in front of the tool reaches for it.
duration: 6.0
seed: 3
profile: ../profiles/panda_sim.yaml
task: {mode: regulation}
avoidance: true
people:
  - name: operator
    face: [0.438, 0.0]
    speed: 1.0
    path:
      - {x: 1.5, y: 0.3}
      - {x: 1.0, y: 0.3, pause: 3.0}
      - {x: 1.5, y: 0.3}
    reach:
      - {arm: right, start: 1.0, ramp: 0.8, duration: 1.5, target: [0.438, 0.0, 0.858]}
cameras:
  - {name: kinect, width: 320, rate: 30.0}
