# Scenario 'over_the_hill': see envs/scenario.py for the format.
description: The goal is hidden behind a drivable crest, so the map starts unknown there. With unknown
  cells planned through at a cost the driver goes over and reaches the goal; with unknown cells impassable
  it reports no_path at once.
world:
  seed: 11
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
      height: 3.0
      sigma: 7.0
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-16, 0, 0.0]
  goal: [15, 0]
  time_limit: 100
runs:
- driver: {unknown_cost: 0.2}
  expect:
    reach_goal: {within: 80}
    pass_through:
    - circle: [0, 0, 3.0]
- driver: {unknown_cost: null}
  expect:
    report_no_path: {within: 5}
