# A box that crosses the route (the paper's moving obstacles, section 4.1): a 2 x 2 m box patrols
# across the open 50 x 30 map at 0.5 m/s, back and forth, in front of a car that drives 1 m/s
# from west to east. The planner is given it every 0.1 s, swept over the next second.
name: moving-box
map: ../maps/open_50x30.yaml
headings: 24
start: {x: 5.0, y: 15.0, yaw: 0.0}
goal: {x: 45.0, y: 15.0}
moving_obstacles:
  - size: [2.0, 2.0]
    path: [[20.0, 3.0], [20.0, 27.0]]
    speed: 0.5
  - size: [2.0, 2.0]
    path: [[32.0, 27.0], [32.0, 3.0]]
    speed: 0.5
