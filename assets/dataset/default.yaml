# offroad dataset: the default generator configuration (DatasetConfig's defaults).
# Sequence i has the seed `seed + i`; that seed alone draws its world, driver and split.
seed: 0
frames_per_sequence: 100     # frames per sequence (one world each)
frame_every: 1               # control steps (0.1 s) between frames
drivers: {astar: 1.0}        # driver name -> weight, one per sequence
splits: {train: 0.8, val: 0.1, test: 0.1}   # by sequence, so by world
goal_distance: [30.0, 60.0]  # start-to-goal distance of the drives, m
stall_s: 10.0                # no 0.5 m of progress in this long: a fresh world, s
world: {}                    # WorldConfig overrides of the base world, e.g. {terrain: {size: 200}}
randomise:                   # [min, max], drawn uniformly per sequence
  terrain:
    hills_amplitude: [0.5, 2.5]   # m
    random_ramps: [0, 4]
    random_ditches: [0, 2]
    random_steps: [0, 3]
    random_rough: [1, 5]
    random_mud: [0, 5]
    random_water: [0, 3]
  objects:
    rocks: [60, 180]
    bushes: [40, 140]
    trees: [10, 50]
  lidar:
    presets: [vlp16]              # uniform over these (vlp16, hdl32, os1_64)
    columns: null                 # null: the preset's own (VLP-16: 1800)
    range_noise: [0.01, 0.03]     # m
    dropout: [0.0, 0.05]          # probability per beam
    bush_porosity: [0.3, 0.7]     # probability a beam passes a bush or canopy
    motion_distortion: false      # each column cast from its own pose (raw + deskewed points)
outputs:
  online_map: true                # the online map's voxels and BEV per frame
  bev_png: true                   # bev/NNNNNN.png per frame
