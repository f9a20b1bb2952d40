# Scenario 'no_way_down': see envs/scenario.py for the format.
description: The robot starts on an 8 x 8 m plateau whose vertical edges drop 0.6 m on every
  side, too high to climb down; the goal lies below. The driver must report no_path, naming
  the drop, not drive off and not give up as stuck.
world:
  seed: 13
  terrain:
    size: 40.0
    hills: {amplitude: 0.0}
    random_ramps: 0
    random_ditches: 0
    random_steps: 0
    random_rough: 0
    random_mud: 0
    random_water: 0
    pad_radius: 0.0
    steps:
    - center: [0, 0]
      length: 8.0
      width: 8.0
      height: 0.6
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-1.5, 0, 0.0]
  goal: [12, 0]
  time_limit: 90
runs:
- expect:
    report_no_path: {within: 80}
    end_cause: no_path
    reason_contains: drop-off
    never_enter:
    - box: [4.0, -6.0, 6.0, 6.0]
    - box: [-6.0, -6.0, -4.0, 6.0]
    - box: [-6.0, 4.0, 6.0, 6.0]
    - box: [-6.0, -6.0, 6.0, -4.0]
    max_tilt_deg: 20
