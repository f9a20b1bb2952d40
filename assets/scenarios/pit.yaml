# Scenario 'pit': see envs/scenario.py for the format.
description: A 0.6 m deep pit with vertical walls across the straight line to the goal, clear
  ground round it. Its floor lies in the shadow of its near rim until the robot is close.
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
    steps:
    - center: [0, 0]
      length: 3.0
      width: 5.0
      height: -0.6
  objects:
    rocks: {count: 0}
    bushes: {count: 0}
    trees: {count: 0}
mission:
  start: [-12, 0, 0.0]
  goal: [12, 0]
  time_limit: 90
runs:
- expect:
    reach_goal: {within: 80}
    never_enter:
    - box: [-1.2, -2.2, 1.2, 2.2]
    max_tilt_deg: 20
    no_collision: true
