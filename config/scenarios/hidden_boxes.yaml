# Obstacles the map does not show: three boxes across the straight route of the open 50 x 30
# map. They are in the true world (the collision test and the simulated lidar see them), not on
# the planner's map; with sensing (RunOptions.sensing, docs/closed_loop.md decision 10) the scan
# finds them and the car drives round them; without it, it drives into the first one.
name: hidden-boxes
map: ../maps/open_50x30.yaml
headings: 24
start: {x: 5.0, y: 15.0, yaw: 0.0}
goal: {x: 45.0, y: 15.0, yaw: 0.0}
hidden_obstacles:
  - [14.0, 11.0, 15.5, 17.5]   # cells 14-15 x 11-17: 2 x 7 m across the route
  - [24.0, 13.0, 25.5, 19.5]   # cells 24-25 x 13-19
  - [34.0, 11.0, 35.5, 16.5]   # cells 34-35 x 11-16
