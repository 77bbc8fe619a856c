# Study 4.1 (paper Fig. 3B): as study41_free, with V-shaped obstacles suddenly placed in front of
# the robot on its way. The paper places them "when the robot reaches (15, 22, 2)"; our obstacle-
# free path (study41_free) does not pass (15, 22), so the V is placed when the robot reaches the
# point of its own path in the same phase of the run: the start of the straight run at x = 18.5,
# heading east (docs/planner.md, decision 'V trigger'): y = 15.5 for the paper's symmetric field,
# y = 13.5 for the forward-preferring default (decision 18), both within 1.2 m of (18.5, 14.5).
# The V opens toward the robot, its apex 7 m ahead; each arm is a staircase of 2 x 2 boxes, so no
# diagonal motion slips through.
name: study41-v
map: ../maps/open_50x30.yaml
headings: 24
start: {x: 5.0, y: 5.0, yaw: 0.0}
goal: {x: 40.0, y: 25.0, yaw: 1.5707963267948966}
events:
  - when: {near: {x: 18.5, y: 14.5}, within: 1.2}
    add_obstacles:
      - [26.0, 15.0, 27.0, 16.0]
      - [25.0, 16.0, 26.0, 17.0]
      - [24.0, 17.0, 25.0, 18.0]
      - [23.0, 18.0, 24.0, 19.0]
      - [22.0, 19.0, 23.0, 20.0]
      - [21.0, 20.0, 22.0, 21.0]
      - [20.0, 21.0, 21.0, 22.0]
      - [25.0, 14.0, 26.0, 15.0]
      - [24.0, 13.0, 25.0, 14.0]
      - [23.0, 12.0, 24.0, 13.0]
      - [22.0, 11.0, 23.0, 12.0]
      - [21.0, 10.0, 22.0, 11.0]
      - [20.0, 9.0, 21.0, 10.0]
