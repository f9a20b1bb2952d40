# Scenario 'gentle_ramp': see envs/scenario.py for the format.
description: 'A 12 deg ramp up to a plateau and down again, 24 m wide, across the straight line: the driver
  goes over it, not around.'
world:
  seed: 5
  terrain:
    size: 40.0
    hills: {amplitude: 0.0}
    random_ramps: 0
    random_ditches: 0
    random_steps: 0
    random_rough: 0
    random_mud: 0
    random_water: 0
    ramps:
    - center: [0, 0]
      yaw: 0.0
      length: 9.409
      width: 24.0
      grade_deg: 12.0
      top_length: 4.0
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-17, 0, 0.0]
  goal: [17, 0]
  time_limit: 100
runs:
- expect:
    reach_goal: {within: 80}
    pass_through:
    - box: [-2, -6, 2, 6]
    max_path_length: 42
