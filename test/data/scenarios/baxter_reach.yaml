# A person steps up to the baxter's tool and reaches for it, then steps back
# (docs/robots.md). The profile (the full safety chain): test/data/profiles/baxter_sim.yaml.
name: baxter_reach
description: A person in front of the tool reaches for it.
duration: 6.0
seed: 3
profile: ../profiles/baxter_sim.yaml
task: {mode: regulation}
avoidance: true
people:
  - name: operator
    face: [1.02, 0.438]
    speed: 1.0
    path:
      - {x: 2.05, y: 0.438}
      - {x: 1.55, y: 0.438, pause: 3.0}
      - {x: 2.05, y: 0.438}
    reach:
      - {arm: right, start: 1.0, ramp: 0.8, duration: 1.5, target: [1.02, 0.438, 0.757]}
cameras:
  - {name: kinect, width: 320, rate: 30.0}
