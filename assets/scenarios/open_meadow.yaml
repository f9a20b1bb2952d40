# Scenario 'open_meadow': see envs/scenario.py for the format.
description: 'Baseline: gentle hills and a few scattered bushes and rocks; drive 36 m to the goal.'
world:
  seed: 1
  terrain:
    size: 40.0
    hills: {amplitude: 0.3, wavelength: 20.0}
    random_ramps: 0
    random_ditches: 0
    random_steps: 0
    random_rough: 0
    random_mud: 0
    random_water: 0
  objects:
    rocks: {count: 8}
    bushes: {count: 8}
    trees: {count: 0}
mission:
  start: [-18, -2, 0.0]
  goal: [17, 3]
  time_limit: 90
runs:
- expect:
    reach_goal: {within: 80}
    no_collision: true
    max_path_length: 48
