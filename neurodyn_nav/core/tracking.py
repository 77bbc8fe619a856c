"""
Non-time-based tracking of a discretised path: conventional and neural dynamics controllers.

The action reference ``s`` is the arc length of the robot's projection onto the desired path
(state-to-reference projection, never the clock). The desired path is the planner's sequence of
command poses, read as a polyline with sharp corners:

* ``theta_d(s)`` is the direction of the segment (its chord), plus ``pi`` on a segment driven in
  reverse (detected from the poses' yaws); ``phi_d(s) = 0`` (``u_d = 0`` in the paper);
* the lateral error ``e1`` is the signed distance to the polyline (left of ``theta_d`` positive,
  REP 103), continuous everywhere, also across the corners;
* at a corner ``theta_d`` steps by the turn angle for a robot on the path or on the inside of the
  turn (the step that makes the conventional controller's ``u2`` jump); on the outside of the turn,
  where the nearest point is the vertex itself, the reference is the zero-radius arc around the
  vertex: ``s`` stays at the vertex and ``theta_d`` turns with the robot, continuously.

Both controllers compute eqn (8), ``u2 = (u1 (a1 e1 + a2 e2 + a3 e3) - beta1) / beta2``: the
conventional one with eqns (9)-(13), the neural dynamics one with eqns (14)-(19), whose additive
states ``v1`` (input ``e_theta``) and ``v2`` (input ``tan(phi)``) are integrated exactly over each
step. ``docs/tracking.md`` derives the error dynamics and gives each reading of the paper taken
here, with the tests that check them:

* ``beta1_reading='derived'`` (default): ``u2 = (|u1| (a1 e1 + a2 sgn(u1) e2 + a3 e3) -
  u1 beta1) / beta2`` with ``beta1 = -sin(e_theta) tan(phi)^2 / l^2``, what differentiating ``e3``
  gives; ``'literal'``: eqns (8), (12), (16) as printed (one ``1/l``, no ``u1`` on ``beta1``). The
  two agree for ``l = 1``, ``u1 = 1``.
* ``gain_reading='unit_dc'`` (default): the additive states enter the controller as ``A_i v_i``,
  a unit-DC-gain low-pass of ``e_theta`` and ``tan(phi)`` (``k_i = A_i``); ``'literal'``: as
  ``k_i v_i`` with ``dv_i/dt = -A_i v_i + input``, a DC gain ``k_i / A_i = 0.05`` that does not
  converge; ``'input_scaled'``: ``dv_i/dt = A_i (input - v_i)``, output ``k_i v_i`` (DC gain
  ``k_i``).

Additions to the paper, each with a switch: a heading guard beyond 90 degrees of (filtered)
heading error, where eqn (8) is singular (``heading_guard``); a taper of the steering rate near
the steering limit (``steer_taper``); a fade-in of the lateral-error step that replacing the path
causes (``replan_blend``). :meth:`TrackingParams.literal` switches all readings to the printed ones
and the guard and the fade-in off.
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from .robot import CarParams, CarState, wrap_angle

KINDS = ('neural', 'conventional')
GAIN_READINGS = ('unit_dc', 'literal', 'input_scaled')
BETA1_READINGS = ('derived', 'literal')

_TIE = 1e-12  # [m] distances this close count as equal (the later segment wins)
_TIE_VERTEX = 1e-9  # [m] closer to a vertex than this counts as on it


@dataclass
class TrackingParams:
    """Gains and options of the tracking controllers (the paper's section 4.2 values)."""

    kind: str = 'neural'  # 'neural' (eqns 8, 14-19) or 'conventional' (eqns 8-13)
    a1: float = -5.0  # [1/m^3] on e1 (all three per metre of travel: u1 multiplies them)
    a2: float = -9.0  # [1/m^2] on e2
    a3: float = -5.0  # [1/m] on e3
    A1: float = 10.0  # [1/s] decay of v1
    k1: float = 0.5  # [1/s] output gain of v1 (literal and input-scaled readings)
    A2: float = 10.0  # [1/s] decay of v2
    k2: float = 0.5  # [1/s] output gain of v2 (literal and input-scaled readings)
    v_d: float = 1.0  # [m/s] desired linear velocity
    gain_reading: str = 'unit_dc'  # 'unit_dc' (chosen), 'literal', 'input_scaled'
    beta1_reading: str = 'derived'  # 'derived' (chosen), 'literal'
    end_lateral_tolerance: float = 0.5  # [m] largest |e1| at which reaching the end counts as done
    end_margin: float = 0.05  # [m] done once s >= length - end_margin (and |e1| in tolerance)
    cusp_margin: float = 0.05  # [m] switch to the next run once s >= its cusp - cusp_margin
    allow_reverse: bool = True  # segments whose poses face against the motion are reversed
    search_ahead: float = 3.0  # [m] projection window ahead of the previous s
    search_behind: float = 1.0  # [m] projection window behind the previous s
    cos_min: float = 0.1  # floor on cos(e_theta) in beta2 (eqn (8) is singular at 90 deg)
    heading_guard: bool = True  # beyond 90 deg: e2 held at +-1, e3 >= 0 damping, e1 faded out
    steer_taper: float = 10.0  # [1/s] |u2| <= taper * (phi_max - |phi|) near the limit; 0: hard
    replan_blend: float = 1.0  # [m] an e1 step caused by set_path fades in over this; 0: off

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f'kind must be one of {KINDS}, got {self.kind!r}')
        if self.gain_reading not in GAIN_READINGS:
            raise ValueError(f'gain_reading must be one of {GAIN_READINGS}, '
                             f'got {self.gain_reading!r}')
        if self.beta1_reading not in BETA1_READINGS:
            raise ValueError(f'beta1_reading must be one of {BETA1_READINGS}, '
                             f'got {self.beta1_reading!r}')
        for name in ('A1', 'A2', 'k1', 'k2', 'v_d', 'end_lateral_tolerance', 'search_ahead'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)}')
        for name in ('end_margin', 'cusp_margin', 'search_behind', 'replan_blend', 'steer_taper'):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f'{name} must be non-negative, got {getattr(self, name)}')
        if not 0.0 < self.cos_min < 1.0:
            raise ValueError(f'cos_min must lie in (0, 1), got {self.cos_min}')

    @classmethod
    def literal(cls, **overrides) -> 'TrackingParams':
        """Parameters with every reading as printed in the paper, no additions (comparison)."""
        overrides.setdefault('gain_reading', 'literal')
        overrides.setdefault('beta1_reading', 'literal')
        overrides.setdefault('heading_guard', False)
        overrides.setdefault('replan_blend', 0.0)
        return cls(**overrides)

    def filter_gains(self) -> tuple:
        """
        Input and output gains ``(b1, c1, b2, c2)`` of the additive states.

        ``dv_i/dt = -A_i v_i + b_i * input_i`` and the controller uses ``c_i v_i`` in place of
        ``e_theta`` (i = 1) and ``tan(phi)`` (i = 2).
        """
        if self.gain_reading == 'unit_dc':
            return 1.0, self.A1, 1.0, self.A2
        if self.gain_reading == 'input_scaled':
            return self.A1, self.k1, self.A2, self.k2
        return 1.0, self.k1, 1.0, self.k2


@dataclass
class TrackingCommand:
    """One output of :meth:`TrackingController.command`."""

    u1: float  # [m/s] linear velocity
    u2: float  # [rad/s] steering rate, clamped to the car's limits (what the robot receives)
    s: float  # [m] action reference: arc length of the projection
    lateral_error: float  # [m] e1, signed distance to the path, left positive
    heading_error: float  # [rad] e_theta = yaw - theta_d, wrapped to [-pi, pi)
    done: bool  # the end of the path is reached within tolerance (then u1 = u2 = 0)
    u2_raw: float = 0.0  # [rad/s] eqn (8) before the limits (what the paper's Fig. 4 plots)


@dataclass
class PathPoint:
    """The projection of a position onto a :class:`PathReference`."""

    s: float  # [m]
    x_d: float  # [m]
    y_d: float  # [m]
    yaw_d: float  # [rad] desired car heading theta_d (travel direction + pi when reversing)
    phi_d: float  # [rad] desired steering angle (0 on a polyline)
    lateral_error: float  # [m] e1, left of yaw_d positive
    direction: int  # +1 forward, -1 reverse
    segment: int  # index of the segment (a vertex belongs to the segment leaving it)
    run: int  # index of the run (maximal set of segments driven in one direction)


class PathReference:
    """
    A discretised path (planner poses) as a polyline parameterised by arc length ``s``.

    Consecutive duplicate positions are merged. A single pose gives the line through it along its
    yaw (length 0). The first segment is extended backwards and the last one forwards, so a robot
    behind the start or past the end still has a lateral error (``s`` is then negative or beyond
    ``length``). Segments are grouped into runs of one direction of travel; a cusp separates runs.
    """

    def __init__(self, poses: np.ndarray, *, allow_reverse: bool = True):
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3 or poses.shape[0] == 0:
            raise ValueError(f'poses must have shape (N, 3) with N >= 1, got {poses.shape}')
        if not np.all(np.isfinite(poses)):
            raise ValueError('poses must be finite')
        keep = [0]
        for i in range(1, len(poses)):
            if math.hypot(*(poses[i, :2] - poses[keep[-1], :2])) > 1e-9:
                keep.append(i)
            else:
                keep[-1] = i  # a repeated position keeps its latest yaw
        self._poses = poses
        pts = poses[keep, :2]
        yaws = poses[keep, 2]
        if len(pts) == 1:
            heading = np.array([yaws[0]])
            length = np.array([0.0])
            sign = np.array([1])
            start = pts.copy()
        else:
            delta = np.diff(pts, axis=0)
            length = np.hypot(delta[:, 0], delta[:, 1])
            heading = np.arctan2(delta[:, 1], delta[:, 0])
            # the poses' mean yaw on each segment tells forward from reverse
            mean_yaw = np.arctan2(np.sin(yaws[:-1]) + np.sin(yaws[1:]),
                                  np.cos(yaws[:-1]) + np.cos(yaws[1:]))
            sign = np.where(np.cos(heading - mean_yaw) < 0.0, -1, 1) if allow_reverse \
                else np.ones(len(heading), dtype=int)
            start = pts[:-1]
        self._points = pts
        self._start = start
        self._heading = heading  # [rad] direction of travel
        self._dir = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        self._len = length
        self._sign = sign.astype(int)
        self._s0 = np.concatenate([[0.0], np.cumsum(length)[:-1]])
        self._length = float(np.sum(length))
        runs = []
        first = 0
        for i in range(1, len(sign)):
            if sign[i] != sign[i - 1]:
                runs.append((first, i - 1))
                first = i
        runs.append((first, len(sign) - 1))
        self._runs = runs
        self._run_of = np.zeros(len(sign), dtype=int)
        for r, (a, b) in enumerate(runs):
            self._run_of[a:b + 1] = r

    @property
    def poses(self) -> np.ndarray:
        """Return the poses as given, (N, 3) [m, m, rad]."""
        return self._poses

    @property
    def points(self) -> np.ndarray:
        """Return the polyline's vertices after merging duplicates, (M, 2) [m]."""
        return self._points

    @property
    def length(self) -> float:
        """Arc length of the polyline [m]."""
        return self._length

    @property
    def end(self) -> tuple:
        """Return the last position ``(x, y)`` [m]."""
        return float(self._points[-1, 0]), float(self._points[-1, 1])

    @property
    def num_runs(self) -> int:
        """Return the number of runs (one more than the number of cusps)."""
        return len(self._runs)

    def run_range(self, run: int) -> tuple:
        """Arc-length interval ``(s_start, s_end)`` [m] and direction (+1/-1) of a run."""
        a, b = self._runs[run]
        return float(self._s0[a]), float(self._s0[b] + self._len[b]), int(self._sign[a])

    def run_at(self, s: float) -> int:
        """Index of the run that contains ``s`` (a cusp belongs to the run after it)."""
        return int(self._run_of[self._segment_at(s)])

    def _segment_at(self, s: float) -> int:
        i = int(np.searchsorted(self._s0, s, side='right')) - 1
        return min(max(i, 0), len(self._s0) - 1)

    def _yaw_of(self, heading: float, sign: int) -> float:
        return wrap_angle(heading + (math.pi if sign < 0 else 0.0))

    def sample(self, s: float) -> tuple:
        """
        Desired ``(x_d, y_d, yaw_d, phi_d)`` at arc length ``s`` [m, m, rad, rad].

        A vertex belongs to the segment leaving it; beyond the ends the end segments extend.
        """
        i = self._segment_at(s)
        p = self._start[i] + (s - self._s0[i]) * self._dir[i]
        return float(p[0]), float(p[1]), self._yaw_of(self._heading[i], self._sign[i]), 0.0

    def project(self, x: float, y: float, *, s_hint: Optional[float] = None) -> float:
        """
        Arc length ``s`` [m] of the nearest point of the path to ``(x, y)``.

        :param s_hint: previous ``s``; restricts the search to its run and to the window
            ``[s_hint - 1 m, s_hint + 3 m]`` so that ``s`` moves continuously along the path.
        """
        return self.locate(x, y, s_hint=s_hint).s

    def locate(self, x: float, y: float, *, s_hint: Optional[float] = None,
               run: Optional[int] = None, ahead: float = 3.0, behind: float = 1.0) -> PathPoint:
        """
        Project ``(x, y)`` onto the path and return the full reference there.

        :param s_hint: previous ``s`` [m]: search only ``[s_hint - behind, s_hint + ahead]``.
        :param run: search only this run (default: the run of ``s_hint``, else the whole path).
        """
        if run is None and s_hint is not None:
            run = self.run_at(s_hint)
        if run is None:
            first, last = 0, len(self._len) - 1
        else:
            if not 0 <= run < len(self._runs):
                raise ValueError(f'run {run} out of range 0..{len(self._runs) - 1}')
            first, last = self._runs[run]
        idx = np.arange(first, last + 1)
        if s_hint is not None:
            s_end = self._s0[idx] + self._len[idx]
            near = (s_end >= s_hint - behind) & (self._s0[idx] <= s_hint + ahead)
            if np.any(near):
                idx = idx[near]
            else:  # the hint lies beyond the run: keep the end segment nearest to it
                idx = idx[[0]] if s_hint < self._s0[first] else idx[[-1]]
        p = np.array([x, y], dtype=float)
        rel = p[None, :] - self._start[idx]
        t = np.sum(rel * self._dir[idx], axis=1)
        lo = np.where(idx == first, -np.inf, 0.0)
        hi = np.where(idx == last, np.inf, self._len[idx])
        t = np.clip(t, lo, hi)
        foot = self._start[idx] + t[:, None] * self._dir[idx]
        dist = np.hypot(p[0] - foot[:, 0], p[1] - foot[:, 1])
        best = int(np.nonzero(dist <= dist.min() + _TIE)[0][-1])  # ties: the later segment
        i = int(idx[best])
        ti = float(t[best])
        q = foot[best]
        heading = float(self._heading[i])
        s = float(self._s0[i] + ti)
        vertex = None
        if ti <= 0.0 and i > first:
            vertex, d_in, d_out = i, self._dir[i - 1], self._dir[i]
        elif ti >= self._len[i] and i < last:
            vertex, d_in, d_out = i + 1, self._dir[i], self._dir[i + 1]
            i = i + 1
            heading = float(self._heading[i])
        if vertex is not None:
            # the vertex is the nearest point only on the outside of the turn (the closed wedge
            # between the two segments' normals): there the reference is the zero-radius arc
            # around it, whose tangent is normal to the robot's offset (theta_d(s) continuous)
            r = p - q
            dist_r = float(np.hypot(r[0], r[1]))
            bisector = d_in + d_out
            if (dist_r > _TIE_VERTEX and float(r @ d_in) >= -1e-9 * dist_r
                    and float(r @ d_out) <= 1e-9 * dist_r and float(np.hypot(*bisector)) > 1e-9):
                tangent = np.array([-r[1], r[0]])
                if float(tangent @ bisector) < 0.0:
                    tangent = -tangent
                heading = math.atan2(tangent[1], tangent[0])
        sign = int(self._sign[i])
        yaw_d = self._yaw_of(heading, sign)
        lateral = -(p[0] - q[0]) * math.sin(yaw_d) + (p[1] - q[1]) * math.cos(yaw_d)  # eqn (9)
        return PathPoint(s=s, x_d=float(q[0]), y_d=float(q[1]), yaw_d=yaw_d, phi_d=0.0,
                         lateral_error=float(lateral), direction=sign, segment=i,
                         run=int(self._run_of[i]))


class TrackingController:
    """
    Non-time-based path tracking, conventional (eqns 8-13) or neural dynamics (8, 14-19).

    Call :meth:`set_path` with the planner's poses (any time: the neural states ``v1``, ``v2`` are
    kept), then :meth:`command` every step with the measured state. ``s`` comes from projecting
    the robot onto the path, so replacing the path needs no re-timing.
    """

    def __init__(self, params: TrackingParams, car: CarParams):
        self._params = params
        self._car = car
        self._path: Optional[PathReference] = None
        self._v1 = 0.0  # additive state fed by e_theta, eqn (18)
        self._v2 = 0.0  # additive state fed by tan(phi), eqn (19)
        self._run = 0
        self._s: Optional[float] = None
        self._done = False
        self._e1_offset = 0.0  # [m] fading remainder of an e1 step caused by set_path
        self._previous: Optional[tuple] = None  # (path, run, s) replaced since the last command
        self._last_distance = 0.0  # [m] |u1| dt of the last command

    @property
    def params(self) -> TrackingParams:
        """Return the controller's parameters."""
        return self._params

    @property
    def path(self) -> Optional[PathReference]:
        """Return the present path reference (None when there is no path)."""
        return self._path

    @property
    def neural_states(self) -> tuple:
        """Return the additive states ``(v1, v2)`` of eqns (18), (19)."""
        return self._v1, self._v2

    def set_path(self, poses: np.ndarray) -> None:
        """
        Replace the plan by ``poses`` (N, 3) [x, y, yaw]; N = 0 empties it.

        The projection restarts near the path's start (the planner's path starts at the robot);
        ``v1`` and ``v2`` are kept, so the commands stay continuous.
        """
        poses = np.asarray(poses, dtype=float)
        if self._path is not None and self._s is not None and self._previous is None:
            self._previous = (self._path, self._run, self._s)
        if poses.size == 0:
            self._path = None
            self._previous = None
            self._e1_offset = 0.0
        else:
            self._path = PathReference(poses, allow_reverse=self._params.allow_reverse)
        self._run = 0
        self._s = None
        self._done = False

    def reset(self) -> None:
        """Zero the neural states and restart at the beginning of the present path."""
        self._v1 = 0.0
        self._v2 = 0.0
        self._run = 0
        self._s = None
        self._done = False
        self._e1_offset = 0.0
        self._previous = None
        self._last_distance = 0.0

    def _blend(self, state: CarState, e1: float) -> float:
        """Return the lateral error for eqn (8): ``e1`` plus the fading step of a replacement."""
        prm = self._params
        if prm.replan_blend <= 0.0:
            self._previous = None
            return e1
        self._e1_offset *= math.exp(-self._last_distance / prm.replan_blend)
        if self._previous is not None:
            path, run, s = self._previous
            self._previous = None
            old = path.locate(state.x, state.y, s_hint=s, run=run, ahead=prm.search_ahead,
                              behind=prm.search_behind)
            # the old path's error (with its own fading step) continues into the new one
            self._e1_offset = old.lateral_error + self._e1_offset - e1
        return e1 + self._e1_offset

    def _locate(self, state: CarState) -> PathPoint:
        prm = self._params
        path = self._path
        hint = self._s if self._s is not None else path.run_range(self._run)[0]
        ref = path.locate(state.x, state.y, s_hint=hint, run=self._run,
                          ahead=prm.search_ahead, behind=prm.search_behind)
        while self._run + 1 < path.num_runs and ref.s >= path.run_range(self._run)[1] \
                - prm.cusp_margin:
            self._run += 1
            hint = path.run_range(self._run)[0]
            ref = path.locate(state.x, state.y, s_hint=hint, run=self._run,
                              ahead=prm.search_ahead, behind=prm.search_behind)
        return ref

    def command(self, state: CarState, dt: float) -> TrackingCommand:
        """
        Compute ``(u1, u2)`` for the present state and integrate ``v1``, ``v2`` over ``dt``.

        :param state: measured robot state (``phi``: the steering state).
        :param dt: time step [s] over which the command is held, non-negative.
        :returns: the command; ``done`` (and zero velocities) once the end is reached.
        """
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt must be non-negative and finite, got {dt}')
        prm = self._params
        car = self._car
        if self._path is None:
            return TrackingCommand(u1=0.0, u2=0.0, s=0.0, lateral_error=0.0, heading_error=0.0,
                                   done=False)
        ref = self._locate(state)
        self._s = ref.s
        e_theta = wrap_angle(state.yaw - ref.yaw_d)
        e1 = ref.lateral_error
        phi = min(max(state.phi, -car.phi_max), car.phi_max)
        tan_phi = math.tan(phi)
        b1, c1, b2, c2 = prm.filter_gains()
        # the additive states, eqns (18)-(19), exact over dt for inputs held constant
        decay1 = math.exp(-prm.A1 * dt)
        decay2 = math.exp(-prm.A2 * dt)
        self._v1 = self._v1 * decay1 + b1 * e_theta * (1.0 - decay1) / prm.A1
        self._v2 = self._v2 * decay2 + b2 * tan_phi * (1.0 - decay2) / prm.A2
        last_run = self._run + 1 >= self._path.num_runs
        if self._done or (last_run and ref.s >= self._path.length - prm.end_margin
                          and abs(e1) <= prm.end_lateral_tolerance):
            self._done = True
            self._last_distance = 0.0
            self._previous = None
            return TrackingCommand(u1=0.0, u2=0.0, s=ref.s, lateral_error=e1,
                                   heading_error=e_theta, done=True)
        u1 = min(prm.v_d, car.v_max) * ref.direction
        self._last_distance = abs(u1) * dt
        u2_raw = self._eqn8(u1, self._blend(state, e1), e_theta, phi, self._v1, self._v2)
        u2 = min(max(u2_raw, -car.phi_rate_max), car.phi_rate_max)
        if dt > 0.0:  # approach the steering limit exponentially, never beyond it in this step
            rate = 1.0 / dt if prm.steer_taper <= 0.0 else min(prm.steer_taper, 1.0 / dt)
            u2 = min(max(u2, rate * (-car.phi_max - phi)), rate * (car.phi_max - phi))
        return TrackingCommand(u1=u1, u2=u2, s=ref.s, lateral_error=e1, heading_error=e_theta,
                               done=False, u2_raw=u2_raw)

    def _eqn8(self, u1: float, e1: float, e_theta: float, phi: float, v1: float,
              v2: float) -> float:
        """Eqn (8) with the conventional (9)-(13) or the neural (14)-(17) terms [rad/s]."""
        prm = self._params
        ell = self._car.wheelbase
        tan_phi = math.tan(phi)
        _, c1, _, c2 = prm.filter_gains()
        if prm.kind == 'neural':
            head = c1 * v1  # replaces e_theta
            curv = c2 * v2  # replaces tan(phi)
        else:
            head = e_theta
            curv = tan_phi
        cos_head = math.cos(head)
        e2 = math.sin(head)  # (10) / (14)
        e3 = curv * cos_head / ell  # (11) / (15)
        fade = 1.0
        if prm.heading_guard:
            # beyond 90 deg sin(head) would weaken: held at +-1 (continuous at 90 deg)
            if cos_head < 0.0:
                e2 = math.copysign(1.0, head)
                e3 = 0.0  # cos(head) < 0 would turn the damping into anti-damping
            # the e1 feedback fades out between cos_head = cos_min and 0 (facing across or away)
            fade = min(1.0, max(cos_head, 0.0) / prm.cos_min)
        beta2 = max(cos_head, prm.cos_min) / (ell * math.cos(phi) ** 2)  # (13) / (17)
        sign = 1.0 if u1 >= 0.0 else -1.0
        if prm.beta1_reading == 'derived':
            # d(e3)/dt = u1 * beta1 + beta2 * u2 with beta1 = -sin(e_theta) tan(phi)^2 / l^2
            drift = u1 * (-math.sin(head) * curv * curv / ell ** 2)
        elif prm.kind == 'neural':
            drift = -c2 * v2 ** 2 * math.sin(head) / ell  # (16) as printed
        else:
            drift = -math.sin(head) * tan_phi * tan_phi / ell  # (12) as printed
        feedback = fade * prm.a1 * e1 + prm.a2 * sign * e2 + prm.a3 * e3
        return (abs(u1) * feedback - drift) / beta2


def error_dynamics(params: TrackingParams, car: CarParams, z: np.ndarray, *,
                   speed: Optional[float] = None) -> np.ndarray:
    """
    Closed-loop error dynamics on a straight path, without the car's limits.

    ``z = (e1, e_theta, phi, v1, v2)``; ``u1 = speed`` (default ``v_d``) and ``u2`` from eqn (8)::

        e1' = u1 sin(e_theta)      e_theta' = u1 tan(phi) / l      phi' = u2
        v1' = -A1 v1 + b1 e_theta  v2' = -A2 v2 + b2 tan(phi)

    :returns: ``dz/dt``.
    """
    speed = params.v_d if speed is None else speed
    e1, e_theta, phi, v1, v2 = (float(v) for v in z)
    b1, _, b2, _ = params.filter_gains()
    controller = TrackingController(params, car)
    u2 = controller._eqn8(speed, e1, e_theta, phi, v1, v2)
    return np.array([speed * math.sin(e_theta), speed * math.tan(phi) / car.wheelbase, u2,
                     -params.A1 * v1 + b1 * e_theta, -params.A2 * v2 + b2 * math.tan(phi)])


def linearised_poles(params: TrackingParams, car: CarParams, *,
                     speed: Optional[float] = None) -> np.ndarray:
    """
    Eigenvalues [1/s] of :func:`error_dynamics` linearised at zero error.

    For the conventional controller ``v1``, ``v2`` do not act and add the poles ``-A1``, ``-A2``.
    """
    h = 1e-6
    jac = np.zeros((5, 5))
    for j in range(5):
        dz = np.zeros(5)
        dz[j] = h
        jac[:, j] = (error_dynamics(params, car, dz, speed=speed)
                     - error_dynamics(params, car, -dz, speed=speed)) / (2.0 * h)
    return np.linalg.eigvals(jac)


def tracking_metrics(t: np.ndarray, u1: np.ndarray, u2: np.ndarray,
                     lateral_error: np.ndarray) -> dict:
    """
    Tracking and smoothness figures of a run sampled at times ``t``.

    ``du2/ds`` is taken per step over the distance the robot travels, ``|u1| dt`` (the projection
    ``s`` can stand still on the outside of a corner); samples with ``u1 = 0`` are left out.

    :returns: ``rms_lateral_error`` [m], ``max_lateral_error`` [m], ``tv_u2`` [rad/s] (total
        variation), ``max_du2_ds`` [rad/(s m)], ``distance`` [m] travelled.
    """
    t = np.asarray(t, dtype=float)
    u1 = np.asarray(u1, dtype=float)
    u2 = np.asarray(u2, dtype=float)
    err = np.asarray(lateral_error, dtype=float)
    if not (t.shape == u1.shape == u2.shape == err.shape and t.ndim == 1):
        raise ValueError('t, u1, u2 and lateral_error must be 1-D arrays of one length')
    moving = np.abs(u1) > 0.0
    if not np.any(moving):
        return {'rms_lateral_error': 0.0, 'max_lateral_error': 0.0, 'tv_u2': 0.0,
                'max_du2_ds': 0.0, 'distance': 0.0}
    idx = np.nonzero(moving)[0]
    t, u1, u2, err = t[idx], u1[idx], u2[idx], err[idx]
    ds = np.abs(u1[:-1]) * np.diff(t)  # [m]
    du2 = np.diff(u2)
    ok = ds > 0.0
    return {
        'rms_lateral_error': float(np.sqrt(np.mean(err ** 2))),
        'max_lateral_error': float(np.max(np.abs(err))),
        'tv_u2': float(np.sum(np.abs(du2))),
        'max_du2_ds': float(np.max(np.abs(du2[ok]) / ds[ok])) if np.any(ok) else 0.0,
        'distance': float(np.sum(ds)),
    }
