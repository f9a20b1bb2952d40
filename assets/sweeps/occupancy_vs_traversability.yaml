# Occupancy alone against traversability-aware costs, across the scenario suite: every
# scenario's A* runs with the traversability costmap (astar) and with occupancy alone
# (astar-occupancy), where a bush is an obstacle and a slope is invisible.
#
#   offroad sweep offroad/assets/sweeps/occupancy_vs_traversability.yaml --out out/occ_vs_trav
name: occupancy vs traversability (scenarios)
scenarios: all
drivers: [astar, astar-occupancy]
timeout_s: 900
