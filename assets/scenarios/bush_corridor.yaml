# Scenario 'bush_corridor': see envs/scenario.py for the format.
description: 'The article''s ''fronds'' case: a dense hedge of bushes (occupied in the LiDAR: only 10%
  of beams pass each bush, yet drivable) blocks the straight line; the long way round its ends is clear.
  The traversability-aware driver drives through the hedge; the occupancy-only driver detours.'
world:
  seed: 3
  terrain:
    size: 40.0
    hills: {amplitude: 0.0}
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
    rows:
    - kind: bush
      start: [-1.0, -13.0]
      end: [-1.0, 13.0]
      spacing: 0.9
      size: 1.7
    - kind: bush
      start: [0.0, -13.0]
      end: [0.0, 13.0]
      spacing: 0.9
      size: 1.7
    - kind: bush
      start: [1.0, -13.0]
      end: [1.0, 13.0]
      spacing: 0.9
      size: 1.7
  lidar: {bush_porosity: 0.1}
mission:
  start: [-8, 0, 0.0]
  goal: [8, 0]
  time_limit: 120
runs:
- driver: {costs: traversability}
  expect:
    reach_goal: {within: 45}
    pass_through:
    - box: [-1.5, -12.0, 1.5, 12.0]
    max_path_length: 22
- driver: {costs: occupancy}
  expect:
    never_enter:
    - box: [-1.5, -12.0, 1.5, 12.0]
