# Safety on the default world generator: the A* driver on traversability costs against
# occupancy alone, 100 seeded episodes each in online mode. The aggregates table counts
# the end causes (rolled_over, no_path, stuck, time_limit, goal) and scores each run's
# map against the ground truth.
#
#   offroad sweep offroad/assets/sweeps/safety.yaml --out out/safety
name: safety (default worlds)
episodes:
  seeds: {start: 1000, stop: 1100}
drivers: [astar, astar-occupancy]
modes: [online]
timeout_s: 1200
