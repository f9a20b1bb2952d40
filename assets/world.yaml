# An example world for `offroad demo --config`, `offroad run --config` and friends.
# Every key is optional: what is left out keeps its default (see offroad.sim.config).
# Lengths are metres, angles radians unless the key says _deg. Unknown keys are errors.
seed: 7                     # the same config and seed always build the same world

terrain:
  size: 40.0                # a 40 m x 40 m square centred on the origin (default 100)
  resolution: 0.2           # heightfield sample spacing
  hills:
    amplitude: 0.8          # gentler rolling hills than the default 1.5 m
  random_ramps: 1
  random_ditches: 1
  random_steps: 0
  patches:
    - {kind: mud, center: [4.0, -4.0], radius: 2.5}

objects:
  rocks: {count: 25}        # scattered over the whole map, clear of the start and goal
  bushes: {count: 20}
  trees: {count: 6}
  rows:                     # a hedge of porous bushes: occupied, yet drivable
    - {kind: bush, start: [-4.0, 6.0], end: [6.0, -4.0], spacing: 0.9, size: 1.2}

lidar:
  preset: vlp16
  columns: 360              # 1 degree azimuth steps

# mission: left out, so the start (-8, -8) and the goal (8, 8) follow from terrain.size
# (the start at -size/5 on both axes, the goal at +size/5). To place them yourself:
#   mission: {start: [-15.0, -15.0, 0.785], goal: [12.0, 10.0]}
# World(config) uses the mission; OffRoadNav-v0 (offroad demo/run/train) draws a new start
# and goal each episode, by default 0.3 to 0.6 times terrain.size apart (12-24 m here).
