# Scenario 'narrow_gap': see envs/scenario.py for the format.
description: A wall of rocks across the map with one gap only just wider than the inflated robot.
world:
  seed: 7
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
    rows:
    - kind: rock
      start: [0.0, -15.0]
      end: [0.0, 15.0]
      spacing: 0.9
      size: 1.1
      gaps:
      - [15.0, 2.1]
mission:
  start: [-10, 3, 0.0]
  goal: [10, -3]
  time_limit: 100
runs:
- expect:
    reach_goal: {within: 80}
    pass_through:
    - box: [-1, -1.2, 1, 1.2]
