# Scenario 'dead_end': see envs/scenario.py for the format.
description: 'The goal sits inside a closed ring of rocks: the driver must report no_path (or stuck),
  not drive forever.'
world:
  seed: 8
  terrain:
    size: 40.0
    hills: {amplitude: 0.0}
    random_ramps: 0
    random_ditches: 0
    random_steps: 0
    random_rough: 0
    random_mud: 0
    random_water: 0
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
    placed:
    - kind: rock
      position: [14.5, 0.0]
      size: 1.3
    - kind: rock
      position: [14.387, 1.001]
      size: 1.3
    - kind: rock
      position: [14.054, 1.952]
      size: 1.3
    - kind: rock
      position: [13.518, 2.806]
      size: 1.3
    - kind: rock
      position: [12.806, 3.518]
      size: 1.3
    - kind: rock
      position: [11.952, 4.054]
      size: 1.3
    - kind: rock
      position: [11.001, 4.387]
      size: 1.3
    - kind: rock
      position: [10.0, 4.5]
      size: 1.3
    - kind: rock
      position: [8.999, 4.387]
      size: 1.3
    - kind: rock
      position: [8.048, 4.054]
      size: 1.3
    - kind: rock
      position: [7.194, 3.518]
      size: 1.3
    - kind: rock
      position: [6.482, 2.806]
      size: 1.3
    - kind: rock
      position: [5.946, 1.952]
      size: 1.3
    - kind: rock
      position: [5.613, 1.001]
      size: 1.3
    - kind: rock
      position: [5.5, 0.0]
      size: 1.3
    - kind: rock
      position: [5.613, -1.001]
      size: 1.3
    - kind: rock
      position: [5.946, -1.952]
      size: 1.3
    - kind: rock
      position: [6.482, -2.806]
      size: 1.3
    - kind: rock
      position: [7.194, -3.518]
      size: 1.3
    - kind: rock
      position: [8.048, -4.054]
      size: 1.3
    - kind: rock
      position: [8.999, -4.387]
      size: 1.3
    - kind: rock
      position: [10.0, -4.5]
      size: 1.3
    - kind: rock
      position: [11.001, -4.387]
      size: 1.3
    - kind: rock
      position: [11.952, -4.054]
      size: 1.3
    - kind: rock
      position: [12.806, -3.518]
      size: 1.3
    - kind: rock
      position: [13.518, -2.806]
      size: 1.3
    - kind: rock
      position: [14.054, -1.952]
      size: 1.3
    - kind: rock
      position: [14.387, -1.001]
      size: 1.3
mission:
  start: [-12, 0, 0.0]
  goal: [10, 0]
  time_limit: 120
runs:
- expect:
    report_no_path: {within: 100}
    never_enter:
    - circle: [10, 0, 3.0]
