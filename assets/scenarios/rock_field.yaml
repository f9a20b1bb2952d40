# Scenario 'rock_field': see envs/scenario.py for the format.
description: A dense rock field between start and goal, with paths through it. The default
  planner (A*, then D* Lite repairs) and the sampling planner (RRT*, a new tree every second)
  both find their way through without touching a rock.
world:
  seed: 2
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
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
    fields:
    - kind: rock
      region: [-10, -12, 10, 12]
      density: 6.0
      size_min: 0.5
      size_max: 1.6
mission:
  start: [-16, 0, 0.0]
  goal: [16, 0]
  time_limit: 100
runs:
- expect:
    reach_goal: {within: 90}
    no_collision: true
- driver: {planner: rrt_star}
  expect:
    reach_goal: {within: 60}
    no_collision: true
    max_path_length: 40
