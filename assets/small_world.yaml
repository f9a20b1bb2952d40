# The 40 m world of bench/bench_rl.py and the shipped ground_truth policy
# (offroad.envs.presets.SMALL_WORLD): a few rocks, bushes and trees on gentle terrain.
seed: 0
terrain:
  size: 40.0
  resolution: 0.2
  hills:
    amplitude: 1.5
    wavelength: 25.0
    octaves: 4
    persistence: 0.45
  hill_list: []
  ramps: []
  ditches: []
  steps: []
  rough: []
  patches: []
  random_ramps: 0
  random_ditches: 0
  random_steps: 1
  random_rough: 1
  random_mud: 1
  random_water: 1
  pad_radius: 3.0
objects:
  rocks:
    count: 25
    size_min: 0.2
    size_max: 2.0
  bushes:
    count: 15
    size_min: 0.6
    size_max: 1.8
  trees:
    count: 4
    trunk_radius_min: 0.12
    trunk_radius_max: 0.3
    canopy_base: 2.2
    canopy_radius_min: 1.5
    canopy_radius_max: 3.0
  placed: []
  rows: []
  fields: []
  min_spacing: 0.5
  region: null
robot:
  max_speed: 1.0
  max_yaw_rate: 2.0
  rollover_limit_deg: 50.0
lidar:
  preset: vlp16
  channels: null
  columns: 360
  elevation_min_deg: null
  elevation_max_deg: null
  max_range: null
  min_range: 0.3
  range_noise: 0.02
  dropout: 0.0
  bush_porosity: 0.5
  mount_height: 0.45
  backend: embree
  motion_distortion: false
  sweep_period: 0.1
mission:
  start:
  - -8.0
  - -8.0
  - 0.0
  goal:
  - 5.0
  - 5.0
physics:
  timestep: 0.005
