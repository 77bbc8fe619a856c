# A target that walks away (the paper's moving target, section 4.1): the goal starts 10 m ahead
# of the car and walks east and then north at 0.3 m/s; the car (1 m/s) catches it. The pursuit
# bound in open space: 10 m / (1.0 - 0.3) m/s = 14.3 s.
name: moving-target
map: ../maps/open_50x30.yaml
headings: 24
start: {x: 5.0, y: 15.0, yaw: 0.0}
moving_goal:
  path: [[15.0, 15.0], [35.0, 15.0], [35.0, 25.0]]
  speed: 0.3
  mode: once
