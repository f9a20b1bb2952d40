# Scenario 'steep_hill': see envs/scenario.py for the format.
description: The straight line crosses a hill whose flanks (up to 37 deg) are steeper than the robot can
  climb (~25-28 deg). The traversability-aware driver goes around on gentle ground (tilt within 20 deg);
  the occupancy-only driver sees no obstacle on the slope and drives up the flank until it tilts past
  25 deg.
world:
  seed: 4
  terrain:
    size: 40.0
    hills: {amplitude: 0.0}
    random_ramps: 0
    random_ditches: 0
    random_steps: 0
    random_rough: 0
    random_mud: 0
    random_water: 0
    hill_list:
    - center: [0, 0]
      height: 5.0
      sigma: 3.5
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-14, 0.5, 0.0]
  goal: [14, 0.5]
  time_limit: 120
runs:
- driver: {costs: traversability}
  expect:
    reach_goal: {within: 90}
    max_tilt_deg: 21.0
    no_collision: true
- driver: {costs: occupancy}
  expect: {peak_tilt_at_least_deg: 25.0}
