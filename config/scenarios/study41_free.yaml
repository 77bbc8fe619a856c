# Study 4.1 (paper Fig. 3A): 50 x 30 x 24 neurons, no obstacles.
# Paper: start (5, 5, 6), target (40, 25, 0), the third number a heading bin of 24 measured as in
# eqn (2) (from +y, clockwise). REP 103 yaw = pi/2 - 2*pi*k/24: bin 6 -> 0 rad, bin 0 -> pi/2.
name: study41-free
map: ../maps/open_50x30.yaml
headings: 24
start: {x: 5.0, y: 5.0, yaw: 0.0}
goal: {x: 40.0, y: 25.0, yaw: 1.5707963267948966}
