"""
Regenerate the shipped maps in config/maps/ (run from the repository root).

The maps are designed from the paper's descriptions (sections 4.1 and 4.3); 1 cell = 1 m, origin
(0, 0), so the paper's grid coordinates are metres. ``python docs/make_maps.py`` rewrites them.
"""

import pathlib

from neurodyn_nav.core.world import FREE, GridGeometry, OccupancyMap, OCCUPIED, save_map
import numpy as np

OUT = pathlib.Path('config/maps')


def _grid(nx, ny):
    return np.full((ny, nx), FREE, dtype=np.int8)


def _box(data, x0, y0, x1, y1):
    """Occupy cells x0..x1, y0..y1 inclusive ([iy, ix] array)."""
    data[y0:y1 + 1, x0:x1 + 1] = OCCUPIED


def open_field():
    """Study 4.1: a 50 x 30 workspace with no static obstacles."""
    return OccupancyMap(GridGeometry(50, 30, 1.0, 0.0, 0.0), _grid(50, 30))


def house(*, door_l_open):
    """
    Study 4.3: a 90 x 90 house with four rooms, five doors and dead-lock traps.

    Door L joins the two upper rooms (start on the left, target on the right); when it is closed,
    the robot must go down through the lower rooms and back up.
    """
    d = _grid(90, 90)
    _box(d, 0, 0, 89, 1)
    _box(d, 0, 88, 89, 89)
    _box(d, 0, 0, 1, 89)
    _box(d, 88, 0, 89, 89)
    _box(d, 44, 0, 45, 89)    # vertical inner wall
    _box(d, 0, 44, 89, 45)    # horizontal inner wall
    # doors (openings of 7 cells): Door L (upper vertical), lower vertical, left and right
    d[62:69, 44:46] = FREE if door_l_open else OCCUPIED
    d[18:25, 44:46] = FREE
    d[44:46, 18:25] = FREE
    d[44:46, 66:73] = FREE
    # dead-lock traps: U-shaped cups that open toward the robot's way
    _box(d, 26, 70, 34, 71)   # upper-left room: cup opening to the west, in line with the start
    _box(d, 26, 80, 34, 81)
    _box(d, 33, 70, 34, 81)
    _box(d, 8, 24, 9, 36)     # lower-left room: cup opening to the north-east
    _box(d, 8, 24, 20, 25)
    _box(d, 56, 8, 57, 20)    # lower-right room: cup opening to the east
    _box(d, 56, 8, 66, 9)
    _box(d, 56, 19, 66, 20)
    _box(d, 60, 56, 74, 57)   # upper-right room: a wall screening the target from the door
    _box(d, 14, 52, 22, 55)   # furniture
    _box(d, 70, 30, 78, 36)
    return OccupancyMap(GridGeometry(90, 90, 1.0, 0.0, 0.0), d)


def asymmetric():
    """Return a small L-shaped test map that reads differently when flipped."""
    d = _grid(12, 8)
    _box(d, 0, 0, 11, 0)      # bottom wall (y = 0) only
    _box(d, 0, 0, 0, 3)       # left stub at the bottom
    return OccupancyMap(GridGeometry(12, 8, 0.5, -1.5, 2.0), d)


def main():
    """Write every shipped map."""
    OUT.mkdir(parents=True, exist_ok=True)
    save_map(OUT / 'open_50x30.yaml', open_field())
    save_map(OUT / 'house_door_open.yaml', house(door_l_open=True))
    save_map(OUT / 'house_door_closed.yaml', house(door_l_open=False))


if __name__ == '__main__':
    main()
