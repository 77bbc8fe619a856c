# The main demo: study 4.3's house with Door L open, and Door L closing as the robot approaches it
# (a sudden change, as in study 4.1): the robot must turn back and go round through the lower rooms.
name: house-door-closes
map: ../maps/house_door_open.yaml
headings: 24
robot_radius: 1.0
start: {x: 8.0, y: 75.0, yaw: 0.0}
goal: {x: 80.0, y: 75.0}
events:
  - when: {near: {x: 32.0, y: 67.5}, within: 2.0}
    add_obstacles:
      - [44.0, 62.0, 45.9, 68.9]
