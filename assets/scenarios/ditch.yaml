# Scenario 'ditch': see envs/scenario.py for the format.
description: A 1 m deep ditch across the whole map, too steep to cross, filled in at one 3 m wide crossing
  point.
world:
  seed: 6
  terrain:
    size: 40.0
    hills: {amplitude: 0.0}
    random_ramps: 0
    random_ditches: 0
    random_steps: 0
    random_rough: 0
    random_mud: 0
    random_water: 0
    ditches:
    - start: [0, -21]
      end: [0, 21]
      width: 3.0
      depth: 1.0
      crossings:
      - [0.73, 3.0]
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-12, -6, 0.0]
  goal: [12, -6]
  time_limit: 120
runs:
- expect:
    reach_goal: {within: 100}
    pass_through:
    - box: [-2.5, 7.5, 2.5, 12.0]
    no_collision: true
