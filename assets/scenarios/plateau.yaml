# Scenario 'plateau': see envs/scenario.py for the format.
description: The robot starts on a 0.6 m plateau with vertical edges; the goal lies beyond its
  east edge, and the one way down is an 8 deg ramp off its south side.
world:
  seed: 12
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
    ramps:
    - center: [-8, -5.0]
      yaw: 1.5707963
      length: 4.27
      width: 4.0
      grade_deg: 8.0
      top_length: 2.0
    steps:
    - center: [-8, 0]
      length: 14.0
      width: 12.0
      height: 0.55
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-9, 2, 0.0]
  goal: [10, 0]
  time_limit: 120
runs:
- expect:
    reach_goal: {within: 110}
    never_enter:
    - box: [-1.0, -5.5, 1.5, 5.5]
    - box: [-17.0, -5.5, -15.0, 5.5]
    - box: [-14.5, 6.0, -1.5, 8.0]
    max_tilt_deg: 25
