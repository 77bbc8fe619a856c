# Study 4.3 (paper Fig. 5): a 90 x 90 x 24 house with four rooms and dead-lock traps, Door L closed.
# Start in the upper-left room facing east, target in the upper-right room, any heading.
name: house-door-closed
map: ../maps/house_door_closed.yaml
headings: 24
robot_radius: 1.0
start: {x: 8.0, y: 75.0, yaw: 0.0}
goal: {x: 80.0, y: 75.0}
