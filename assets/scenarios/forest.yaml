# Scenario 'forest': see envs/scenario.py for the format.
description: 'A forest: colliding trunks under wide canopies that the LiDAR sees above the robot; canopies
  must not block the path.'
world:
  seed: 9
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
    trees: {count: 0, canopy_base: 2.2, canopy_radius_min: 2.0, canopy_radius_max: 3.0}
    fields:
    - kind: tree
      region: [-12, -12, 12, 12]
      density: 1.5
      size_min: 0.25
      size_max: 0.5
mission:
  start: [-16, 0, 0.0]
  goal: [16, 0]
  time_limit: 100
runs:
- expect:
    reach_goal: {within: 90}
    no_collision: true
    max_path_length: 45
