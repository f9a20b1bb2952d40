# Scenario 'ramp_side_edge': see envs/scenario.py for the format.
description: The robot starts on a 0.4 m high ramp top whose sides drop off vertically; the
  goal lies diagonally across its south side edge. The way is along the top and down the
  ramp's far end, not off the side.
world:
  seed: 14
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
    - center: [0, 0]
      yaw: 0.0
      length: 3.8
      width: 5.0
      grade_deg: 6.0
      top_length: 8.0
      side_blend: 0.0
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-3, 1.2, -0.5]
  goal: [8, -9]
  time_limit: 90
runs:
- expect:
    reach_goal: {within: 80}
    never_enter:
    - box: [-4.0, -3.6, 4.0, -2.6]
    - box: [-4.0, 2.6, 4.0, 3.6]
    max_tilt_deg: 20
