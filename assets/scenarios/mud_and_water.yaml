# Scenario 'mud_and_water': see envs/scenario.py for the format.
description: 'Drivable but costly mud and water patches on the straight line, with a cheap way around
  them: the driver goes around.'
world:
  seed: 10
  terrain:
    size: 40.0
    hills: {amplitude: 0.0}
    random_ramps: 0
    random_ditches: 0
    random_steps: 0
    random_rough: 0
    random_mud: 0
    random_water: 0
    patches:
    - kind: mud
      center: [-4, 0]
      radius: 2.5
    - kind: water
      center: [4, 0]
      radius: 2.5
      depth: 0.1
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-14, 0, 0.0]
  goal: [14, 0]
  time_limit: 90
  lidar: vlp16
  lidar_columns: 450
runs:
- expect:
    reach_goal: {within: 80}
    never_enter:
    - circle: [-4, 0, 1.2]
    - circle: [4, 0, 1.2]
