"""
Study 4.2 of the paper: tracking a simple discretised path from (2, 2) to (25, 25).

The path is made as the planner makes its command poses: motions of the 24-heading lattice (one
1 m cell of arc, straight or turning by one 15 degree bin), the end point of each motion rounded
to the grid (halves away from zero). The result is a staircase of integer cells whose chords turn
by 45 degrees while the poses' headings turn by 15 degrees a cell. Both controllers track it with
the paper's parameters (``TrackingParams()``), closed loop with the car model, ``s`` from
projection, a fixed step ``dt``.

Two cars: the project's (``CarParams()``, steering limited to ``phi_max = atan(2.6 l K_lattice)``
= 0.60 rad (34 deg), 2.6 times the lattice's curvature: robot.CURVATURE_MARGIN) and an almost
unconstrained one (:func:`unconstrained_car`), which is what the paper's Fig. 4 assumes (it
states no steering limit).
"""

import dataclasses
import math
from typing import Optional

from neurodyn_nav.core.robot import CarParams, CarState, step
from neurodyn_nav.core.tracking import tracking_metrics, TrackingController, TrackingParams
import numpy as np

#: The 4.2 path: straight (S), left (L) and right (R) lattice motions from (2, 2) heading 0.
STUDY_MOVES = 'SSSLLLSSSSLLLSSSSSSRRRSSSSSRRRSSS'
STUDY_START = (2, 2, 0)  # (ix, iy, heading bin)
STUDY_GOAL = (25, 25)
STUDY_DT = 0.01  # [s] closed-loop step (du2/ds is a finite difference over v_d * dt)


def _round_half_away(value: float) -> int:
    value = round(float(value), 9)
    return int(math.copysign(math.floor(abs(value) + 0.5), value))


def lattice_poses(moves: str = STUDY_MOVES, *, start: tuple = STUDY_START, n_theta: int = 24,
                  step_cells: float = 1.0) -> np.ndarray:
    """
    Poses ``[x, y, yaw]`` visited by a sequence of lattice motions (the planner's output).

    :param moves: one letter per motion: ``S`` straight, ``L`` left, ``R`` right turn (forward);
        ``s``, ``l``, ``r`` the same driven backwards (the reverse of the forward arc).
    :param start: ``(ix, iy, k)`` integer cell and heading bin.
    :returns: (len(moves) + 1, 3) array [m, m, rad], yaw in REP 103.
    """
    ix, iy, k = (int(v) for v in start)
    bin_width = 2.0 * math.pi / n_theta
    k_max = bin_width / step_cells  # [1/cell]
    out = [(ix, iy, k)]
    for move in moves:
        if move not in 'SLRslr':
            raise ValueError(f'unknown motion {move!r} (use S, L, R, s, l, r)')
        backward = move.islower()
        turn = {'s': 0, 'l': 1, 'r': -1}[move.lower()]
        # a backward motion retraces the forward arc that arrives at this heading
        k_from = (k - turn) % n_theta if backward else k
        theta = k_from * bin_width
        if turn == 0:
            dx, dy = step_cells * math.cos(theta), step_cells * math.sin(theta)
        else:
            curvature = turn * k_max
            end = theta + curvature * step_cells
            dx = (math.sin(end) - math.sin(theta)) / curvature
            dy = (math.cos(theta) - math.cos(end)) / curvature
        dx, dy = _round_half_away(dx), _round_half_away(dy)
        if backward:
            ix, iy, k = ix - dx, iy - dy, k_from
        else:
            ix, iy, k = ix + dx, iy + dy, (k + turn) % n_theta
        out.append((ix, iy, k))
    poses = np.array([[x, y, (kk * bin_width + math.pi) % (2.0 * math.pi) - math.pi]
                      for x, y, kk in out], dtype=float)
    return poses


def study_path() -> np.ndarray:
    """Return the 4.2 path: (34, 3) poses from (2, 2) to (25, 25), four 45 degree turns."""
    return lattice_poses(STUDY_MOVES, start=STUDY_START)


def unconstrained_car() -> CarParams:
    """Return a car whose steering limits do not bind on the 4.2 path (the paper's robot)."""
    return CarParams(phi_max=1.4, phi_rate_max=100.0)


def simulate(poses: np.ndarray, params: TrackingParams, car: CarParams, *,
             start: Optional[CarState] = None, dt: float = STUDY_DT,
             t_max: Optional[float] = None) -> dict:
    """
    Simulate one controller in closed loop on a fixed path.

    :param start: initial state (default: the first pose, steering straight).
    :param t_max: time limit [s] (default: twice the path's length at ``v_d``, plus 10 s).
    :returns: arrays ``t, x, y, yaw, phi, s, u1, u2, u2_raw, lateral_error, heading_error`` (one
        sample per step, the state before the step's command) and ``done`` (bool).
    """
    if not dt > 0.0:
        raise ValueError(f'dt must be positive, got {dt}')
    controller = TrackingController(params, car)
    controller.set_path(poses)
    if start is None:
        start = CarState(x=float(poses[0, 0]), y=float(poses[0, 1]), yaw=float(poses[0, 2]))
    if t_max is None:
        t_max = 2.0 * controller.path.length / params.v_d + 10.0
    names = ('t', 'x', 'y', 'yaw', 'phi', 's', 'u1', 'u2', 'u2_raw', 'lateral_error',
             'heading_error')
    rows = []
    state = start
    done = False
    for k in range(int(math.ceil(t_max / dt)) + 1):
        cmd = controller.command(state, dt)
        rows.append((k * dt, state.x, state.y, state.yaw, state.phi, cmd.s, cmd.u1, cmd.u2,
                     cmd.u2_raw, cmd.lateral_error, cmd.heading_error))
        if cmd.done:
            done = True
            break
        state = step(state, cmd.u1, cmd.u2, dt, car)
    data = np.array(rows, dtype=float)
    series = {name: data[:, i] for i, name in enumerate(names)}
    series['done'] = done
    return series


def series_metrics(series: dict) -> dict:
    """
    :func:`tracking_metrics` of a simulated run, on the generated and the applied ``u2``.

    Keys: ``rms_lateral_error``, ``max_lateral_error`` [m], ``tv_u2`` [rad/s], ``max_du2_ds``
    [rad/(s m)] of the generated command (eqn (8), the paper's Fig. 4), ``tv_u2_applied`` and
    ``max_du2_ds_applied`` of the command after the car's limits, ``distance`` [m], ``done``.
    """
    keep = series['u1'] != 0.0
    t, u1, err = series['t'][keep], series['u1'][keep], series['lateral_error'][keep]
    generated = tracking_metrics(t, u1, series['u2_raw'][keep], err)
    applied = tracking_metrics(t, u1, series['u2'][keep], err)
    out = dict(generated)
    out['tv_u2_applied'] = applied['tv_u2']
    out['max_du2_ds_applied'] = applied['max_du2_ds']
    out['done'] = bool(series['done'])
    return out


def run_study(*, car: Optional[CarParams] = None, dt: float = STUDY_DT,
              params: Optional[TrackingParams] = None, poses: Optional[np.ndarray] = None) -> dict:
    """
    Study 4.2: both controllers on the discretised path.

    :param car: the robot (default ``CarParams()``, the project's car).
    :param params: base parameters (default the paper's); ``kind`` is set per controller.
    :returns: ``{'poses': (N, 3), 'dt': dt, 'neural': {'series', 'metrics'},
        'conventional': {...}, 'ratio_max_du2_ds': conventional / neural,
        'ratio_rms_lateral_error': neural / conventional}``.
    """
    car = CarParams() if car is None else car
    base = TrackingParams() if params is None else params
    poses = study_path() if poses is None else np.asarray(poses, dtype=float)
    out = {'poses': poses, 'dt': dt}
    for kind in ('neural', 'conventional'):
        prm = dataclasses.replace(base, kind=kind)
        series = simulate(poses, prm, car, dt=dt)
        out[kind] = {'series': series, 'metrics': series_metrics(series)}
    neural, conventional = out['neural']['metrics'], out['conventional']['metrics']
    out['ratio_max_du2_ds'] = conventional['max_du2_ds'] / neural['max_du2_ds']
    out['ratio_rms_lateral_error'] = (neural['rms_lateral_error']
                                      / conventional['rms_lateral_error'])
    return out


def off_path_run(params: TrackingParams, car: Optional[CarParams] = None, *,
                 offset: float = 2.0, heading_error: float = math.pi / 4, length: float = 40.0,
                 dt: float = STUDY_DT) -> dict:
    """
    Start ``offset`` [m] left of a straight path (+x), ``heading_error`` [rad] off, and track.

    :returns: the series of :func:`simulate` plus ``settle_s`` [m]: the arc length after which
        ``|e1|`` stays below 5 cm (``inf`` if it never does).
    """
    car = CarParams() if car is None else car
    poses = np.array([[float(x), 0.0, 0.0] for x in range(int(length) + 1)])
    series = simulate(poses, params, car, dt=dt,
                      start=CarState(x=0.0, y=offset, yaw=heading_error))
    big = np.nonzero(np.abs(series['lateral_error']) >= 0.05)[0]
    if len(big) == 0:
        settle = 0.0
    elif big[-1] + 1 < len(series['s']):
        settle = float(series['s'][big[-1] + 1])
    else:
        settle = math.inf
    series['settle_s'] = settle
    return series


def reading_comparison(car: Optional[CarParams] = None, dt: float = STUDY_DT) -> dict:
    """
    Run the neural controller under each reading of the paper (4.2 and a 0.5 m offset).

    :returns: ``{label: {'study': metrics, 'offset_settle_s': m, 'offset_final_error': m}}`` for
        ``chosen`` (unit DC gain, derived beta1), ``literal`` (as printed), ``literal_gains``
        (printed gains, derived beta1), ``input_scaled``.
    """
    car = CarParams() if car is None else car
    readings = {
        'chosen': TrackingParams(),
        'literal': TrackingParams.literal(),
        'literal_gains': TrackingParams(gain_reading='literal'),
        'input_scaled': TrackingParams(gain_reading='input_scaled'),
    }
    out = {}
    for label, prm in readings.items():
        study = series_metrics(simulate(study_path(), prm, car, dt=dt))
        offset = off_path_run(prm, car, offset=0.5, heading_error=0.0, dt=dt)
        out[label] = {'study': study, 'offset_settle_s': offset['settle_s'],
                      'offset_final_error': float(abs(offset['lateral_error'][-1])),
                      'offset_max_error': float(np.max(np.abs(offset['lateral_error'])))}
    return out
