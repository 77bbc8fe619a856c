"""
The map-frame pose of the robot from odometry and a localization correction, ROS-free.

Odometry comes in frame ``odom`` (continuous, drifting); a localizer (AMCL's ``amcl_pose``)
gives the pose in ``map`` now and then, stamped in the past. The map-frame pose is
``T_map_odom * T_odom_base``: the correction ``T_map_odom = L * inverse(O(t_L))`` is computed when
a localization pose ``L`` arrives, from the odometry pose ``O`` *at the localization's stamp*
``t_L``, interpolated in a short history of odometry poses kept by stamp. A localizer that
publishes the correction itself (TF's ``map -> odom``) gives ``T_map_odom`` directly
(:meth:`PoseEstimator.add_correction`). Odometry already in ``map`` needs no correction and
passes through.

Poses are ``(x, y, yaw)`` tuples in SE(2) [m, m, rad], yaw wrapped to ``[-pi, pi)``
(:func:`neurodyn_nav.core.robot.wrap_angle`). Time is the caller's: stamps are float seconds of
the ROS clock, passed in; nothing here reads a clock.

Decisions:

- Interpolation is the SE(2) geodesic (a constant body twist between two odometry poses), exact
  for a car driving a constant-curvature arc between two samples, where a straight line between
  the positions is not.
- A localization stamped after the newest odometry, by at most ``tolerance``, *waits*: it is
  applied when an odometry pose at or past its stamp arrives, interpolated then (exact, no
  extrapolation of the motion); until then the previous correction holds. Further ahead is
  refused: the odometry has stopped or the clocks disagree. Several may wait (a stream of them
  dated ahead, as AMCL dates its ``map -> odom`` by its ``transform_tolerance``): each is
  applied in stamp order when the odometry reaches its stamp, as tf2 looks a transform up at
  its stamp.
- A localization older than the whole odometry history, or older than the correction in use
  (out of order), is refused; the correction in use holds.
- A correction given as it is (:meth:`PoseEstimator.add_correction`: a localizer's
  ``map -> odom`` transform, TF) follows the same ordering rules: older than the correction in
  use is refused, up to ``tolerance`` ahead of the newest odometry waits for it, further ahead
  is refused. It needs no odometry at its stamp, so it is taken before any odometry and when it
  is older than the history.
- The odometry's frame is the one in use: a message in the other frame (``map`` among ``odom``,
  two publishers) is refused until the frame in use has been silent for ``history``; a stray
  message must not throw the history away.
- An odometry stamp more than ``tolerance`` before the newest (a simulator reset, ``/clock``
  jumping back) clears the history, the correction and a waiting localization, and is reported;
  one less far back is dropped (and reported), so the history stays ordered.
"""

import bisect
from dataclasses import dataclass
import math
from typing import Optional, Tuple

from neurodyn_nav.core.robot import wrap_angle

Pose2 = Tuple[float, float, float]  # (x [m], y [m], yaw [rad])

#: Most odometry poses kept, whatever their rate (1 kHz for 10 s).
MAX_ENTRIES = 10_000
#: Below this turn [rad] the twist formulas use their series.
_SMALL_ANGLE = 1e-6


def _finite(values, what):
    """Return ``values`` as floats, or raise ValueError naming ``what``."""
    values = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'{what} must be finite, got {values}')
    return values


def compose(a: Pose2, b: Pose2) -> Pose2:
    """Return ``a * b``: pose ``b`` given in frame ``a``, expressed in ``a``'s parent frame."""
    ax, ay, ayaw = a
    bx, by, byaw = b
    c, s = math.cos(ayaw), math.sin(ayaw)
    return (ax + c * bx - s * by, ay + s * bx + c * by, wrap_angle(ayaw + byaw))


def inverse(a: Pose2) -> Pose2:
    """Return the inverse of pose ``a`` (composed with ``a``, the identity)."""
    x, y, yaw = a
    c, s = math.cos(yaw), math.sin(yaw)
    return (-c * x - s * y, s * x - c * y, wrap_angle(-yaw))


def _v_terms(angle):
    """Return ``(sin(a)/a, (1 - cos(a))/a)`` of the SE(2) exponential, safe near 0."""
    if abs(angle) < _SMALL_ANGLE:
        return 1.0 - angle * angle / 6.0, 0.5 * angle - angle ** 3 / 24.0
    return math.sin(angle) / angle, (1.0 - math.cos(angle)) / angle


def _log(pose):
    """Return the twist ``(vx, vy, w)`` whose exponential is ``pose`` (turn in (-pi, pi])."""
    x, y, yaw = pose
    a, b = _v_terms(yaw)
    det = a * a + b * b
    return ((a * x + b * y) / det, (a * y - b * x) / det, yaw)


def _exp(twist):
    """Return the pose reached by the constant body twist ``(vx, vy, w)`` over unit time."""
    vx, vy, w = twist
    a, b = _v_terms(w)
    return (a * vx - b * vy, b * vx + a * vy, wrap_angle(w))


def interpolate(a: Pose2, b: Pose2, t: float) -> Pose2:
    """
    Return the pose a fraction ``t`` of the way from ``a`` (t = 0) to ``b`` (t = 1).

    The SE(2) geodesic: ``a * exp(t log(inverse(a) * b))``, a constant-curvature arc (exact for
    a car on one arc; the turn between the two is taken the short way, within pi).
    """
    a = _finite(a, 'pose a')
    b = _finite(b, 'pose b')
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f'interpolation fraction must be finite, got {t}')
    if t == 0.0:
        return (a[0], a[1], wrap_angle(a[2]))
    if t == 1.0:
        return (b[0], b[1], wrap_angle(b[2]))
    vx, vy, w = _log(compose(inverse(a), b))
    return compose(a, _exp((t * vx, t * vy, t * w)))


@dataclass(frozen=True)
class PoseParams:
    """Frames and time limits of :class:`PoseEstimator`."""

    map_frame: str = 'map'
    odom_frame: str = 'odom'
    history: float = 2.0  # [s] odometry kept to look up a localization's stamp
    max_correction_age: float = 0.0  # [s] a correction older than this gives no pose; 0: none
    tolerance: float = 0.1  # [s] a localization may be this far after the newest odometry

    def __post_init__(self):
        for name in ('map_frame', 'odom_frame'):
            value = getattr(self, name)
            if not (isinstance(value, str) and value.strip('/')):
                raise ValueError(f'{name} must be a non-empty frame name, got {value!r}')
        if not (math.isfinite(self.history) and self.history > 0.0):
            raise ValueError(f'history must be a finite number > 0 [s], got {self.history!r}')
        if not (math.isfinite(self.max_correction_age) and self.max_correction_age >= 0.0):
            raise ValueError('max_correction_age must be a finite number >= 0 [s] (0: a '
                             f'correction holds until the next), got {self.max_correction_age!r}')
        if not (math.isfinite(self.tolerance) and self.tolerance >= 0.0):
            raise ValueError(f'tolerance must be a finite number >= 0 [s], got '
                             f'{self.tolerance!r}')


def _frame(name):
    """Return a frame name without the leading slash of ROS 1 (tf2 frames have none)."""
    return name.lstrip('/')


class PoseEstimator:
    """
    The map-frame pose from odometry and occasional localization poses (module docstring).

    Bad input raises ValueError with the reason and leaves the estimator as it was.
    """

    def __init__(self, params: Optional[PoseParams] = None):
        """Create an estimator with no odometry and no correction yet."""
        self.params = params or PoseParams()
        self._map = _frame(self.params.map_frame)
        self._odom = _frame(self.params.odom_frame)
        self._why_not = ''
        self._reset_note = ''
        #: what :attr:`why_not` says when no odometry has come ('' for the default): the
        #: caller names its source (a topic, or TF)
        self.missing_odometry = ''
        #: what :attr:`why_not` says when the odometry is in ``odom_frame`` and no correction
        #: has come ('' for the default, which names a localization topic)
        self.missing_correction = ''
        self.reset()

    def reset(self) -> None:
        """Forget the odometry history, the correction and any waiting localization."""
        self._stamps = []
        self._poses = []
        self._frame = None
        self._correction = None
        self._correction_stamp = None
        #: (stamp, pose, is_correction) that wait for odometry at their stamps, oldest first
        #: (within ``tolerance`` ahead of the newest odometry, so a few)
        self._pending = []

    @property
    def newest_stamp(self) -> Optional[float]:
        """Return the stamp [s] of the newest odometry, or None (none yet)."""
        return self._stamps[-1] if self._stamps else None

    @property
    def correction(self) -> Optional[Pose2]:
        """Return the correction ``T_map_odom`` in use, or None (none yet, or pass-through)."""
        return self._correction

    @property
    def correction_stamp(self) -> Optional[float]:
        """Return the stamp [s] of the localization or correction in use, or None."""
        return self._correction_stamp

    @property
    def passthrough(self) -> bool:
        """Return True when the newest odometry is in the map frame (no correction)."""
        return self._frame == self._map

    @property
    def why_not(self) -> str:
        """Return why the last :meth:`pose` gave None ('' when it gave a pose)."""
        return self._why_not

    def add_odometry(self, stamp: float, x: float, y: float, yaw: float, *,
                     frame: str) -> Optional[str]:
        """
        Add an odometry pose (frame ``odom_frame``, or ``map_frame`` to pass through).

        :returns: None, or a report when the sample was dropped or the history cleared (a stamp
            jumping back, a frame change); the caller logs it.
        """
        stamp, x, y, yaw = _finite((stamp, x, y, yaw), 'odometry stamp and pose')
        frame = _frame(str(frame))
        if frame not in (self._odom, self._map):
            raise ValueError(f'odometry is in frame {frame!r}: expected {self._odom!r} '
                             f'(corrected by localization) or {self._map!r} (passed through)')
        report = None
        if self._stamps and frame != self._frame:
            if stamp - self._stamps[-1] <= self.params.history:
                raise ValueError(
                    f'odometry is in frame {frame!r}, while the odometry in use is in '
                    f'{self._frame!r} (two publishers of odometry?): refused; the frame may '
                    f'change once {self._frame!r} has been silent for {self.params.history} s')
            report = (f'odometry frame changed from {self._frame!r} to {frame!r} (the old one '
                      f'silent for {stamp - self._stamps[-1]:.3f} s): history and correction '
                      'cleared')
            self.reset()
        elif self._stamps and stamp < self._stamps[-1]:
            newest = self._stamps[-1]
            if newest - stamp <= self.params.tolerance:
                return (f'odometry at t={stamp:.3f} s is older than the newest '
                        f'(t={newest:.3f} s): dropped')
            report = (f'odometry stamp went back from t={newest:.3f} s to t={stamp:.3f} s (a '
                      'simulator reset or /clock jumping back): history and correction cleared')
            self.reset()
        if report is not None:
            self._reset_note = report
        self._frame = frame
        pose = (x, y, wrap_angle(yaw))
        if self._stamps and stamp == self._stamps[-1]:
            self._poses[-1] = pose
        else:
            self._stamps.append(stamp)
            self._poses.append(pose)
        self._trim()
        while self._pending and stamp >= self._pending[0][0]:
            pending = self._pending.pop(0)
            if not pending[2] and pending[0] < self._stamps[0]:
                # the odometry paused for longer than history (a correction needs no odometry)
                report = (f'localization pose at t={pending[0]:.3f} s waited for odometry that '
                          f'came {stamp - pending[0]:.3f} s later, beyond the history: dropped')
                continue
            self._apply(*pending)
        return report

    def _trim(self):
        """Drop odometry older than ``history`` before the newest, and beyond MAX_ENTRIES."""
        cut = bisect.bisect_left(self._stamps, self._stamps[-1] - self.params.history)
        cut = max(cut, len(self._stamps) - MAX_ENTRIES)
        if cut > 0:
            del self._stamps[:cut]
            del self._poses[:cut]

    def odometry_at(self, stamp: float) -> Optional[Pose2]:
        """Return the odometry pose at ``stamp`` [s] (interpolated), or None outside history."""
        stamps = self._stamps
        if not stamps or not stamps[0] <= stamp <= stamps[-1]:
            return None
        i = bisect.bisect_left(stamps, stamp)
        if stamps[i] == stamp:
            return self._poses[i]
        t0, t1 = stamps[i - 1], stamps[i]
        return interpolate(self._poses[i - 1], self._poses[i], (stamp - t0) / (t1 - t0))

    def add_localization(self, stamp: float, x: float, y: float, yaw: float) -> Optional[Pose2]:
        """
        Add a localization pose in the map frame; compute the correction from it.

        :returns: the correction ``T_map_odom`` now in use, or None when the pose waits for
            odometry at its stamp (at most ``tolerance`` ahead).
        :raises ValueError: non-finite, no odometry yet, odometry in the map frame, older than
            the odometry history or the correction in use, or too far ahead of the odometry.
        """
        stamp, x, y, yaw = _finite((stamp, x, y, yaw), 'localization stamp and pose')
        where = f'localization pose at t={stamp:.3f} s'
        if not self._stamps:
            raise ValueError(f'{where}: no odometry has come yet, so there is nothing to correct '
                             '(the correction needs the odometry pose at its stamp)')
        if self.passthrough:
            raise ValueError(f'{where}: the odometry is already in {self._map!r}, so no '
                             f'correction is needed (passed through); publish odometry in '
                             f'{self._odom!r} to use a localizer')
        oldest, newest = self._stamps[0], self._stamps[-1]
        if stamp < oldest:
            raise ValueError(f'{where} is older than the odometry it corrects (kept from '
                             f't={oldest:.3f} s to t={newest:.3f} s, history '
                             f'{self.params.history} s): dropped; the correction in use holds')
        if self._correction_stamp is not None and stamp < self._correction_stamp:
            raise ValueError(f'{where} is older than the correction in use (from '
                             f't={self._correction_stamp:.3f} s): dropped, out of order')
        if stamp > newest + self.params.tolerance:
            raise ValueError(f'{where} is {stamp - newest:.3f} s newer than the newest odometry '
                             f'(t={newest:.3f} s, tolerance {self.params.tolerance} s): the '
                             'odometry has stopped or the clocks disagree; dropped')
        pose = (x, y, wrap_angle(yaw))
        if stamp > newest:
            self._wait(stamp, pose, False)
            return None
        return self._apply(stamp, pose, False)

    def add_correction(self, stamp: float, x: float, y: float, yaw: float) -> Optional[Pose2]:
        """
        Add the correction ``T_map_odom`` itself at ``stamp`` (a localizer's map -> odom, TF).

        The ordering rules of :meth:`add_localization`: older than the correction in use is
        refused (out of order); up to ``tolerance`` ahead of the newest odometry waits for
        odometry at its stamp; further ahead is refused. Unlike a localization pose it needs no
        odometry at its stamp: before any odometry, or older than the history, it is taken.

        :returns: the correction now in use, or None when it waits for odometry.
        :raises ValueError: non-finite, odometry in the map frame, out of order, or too far
            ahead of the odometry.
        """
        stamp, x, y, yaw = _finite((stamp, x, y, yaw), 'correction stamp and pose')
        where = f'{self._map} -> {self._odom} correction at t={stamp:.3f} s'
        if self._stamps and self.passthrough:
            raise ValueError(f'{where}: the odometry is already in {self._map!r}, so no '
                             f'correction is needed (passed through); the robot has two '
                             f'parents, {self._map!r} and {self._odom!r}?')
        if self._correction_stamp is not None and stamp < self._correction_stamp:
            raise ValueError(f'{where} is older than the correction in use (from '
                             f't={self._correction_stamp:.3f} s): dropped, out of order')
        pose = (x, y, wrap_angle(yaw))
        if self._stamps:
            newest = self._stamps[-1]
            if stamp > newest + self.params.tolerance:
                raise ValueError(f'{where} is {stamp - newest:.3f} s newer than the newest '
                                 f'odometry (t={newest:.3f} s, tolerance '
                                 f'{self.params.tolerance} s): the odometry has stopped, the '
                                 'clocks disagree or the transform is dated ahead; dropped')
            if stamp > newest:
                self._wait(stamp, pose, True)
                return None
        return self._apply(stamp, pose, True)

    def _wait(self, stamp, pose, is_correction):
        """Keep a localization or correction until odometry at its stamp comes (in order)."""
        i = bisect.bisect_right([p[0] for p in self._pending], stamp)
        self._pending.insert(i, (stamp, pose, is_correction))

    def _apply(self, stamp, pose, is_correction):
        """Set the correction: ``pose`` itself, or from a localization pose at ``stamp``."""
        if is_correction:
            self._correction = pose
        else:  # a localization pose, inside the history
            self._correction = compose(pose, inverse(self.odometry_at(stamp)))
        self._correction_stamp = stamp
        self._reset_note = ''
        return self._correction

    def pose(self, now: Optional[float] = None) -> Optional[Tuple[float, float, float, float]]:
        """
        Return the map-frame pose ``(x, y, yaw, stamp)`` of the newest odometry, or None.

        ``now`` [s] (default: the newest odometry stamp) ages the correction against
        ``max_correction_age``. When None, :attr:`why_not` says why.
        """
        if now is not None:
            now = float(now)
            if not math.isfinite(now):
                raise ValueError(f'now must be finite, got {now}')
        self._why_not = self._reason(now)
        if self._why_not:
            return None
        x, y, yaw = self._poses[-1]
        if not self.passthrough:
            x, y, yaw = compose(self._correction, (x, y, yaw))
        return (x, y, yaw, self._stamps[-1])

    def _reason(self, now):
        """Return why there is no map-frame pose now ('' when there is one)."""
        if not self._stamps:
            reason = self.missing_odometry or (
                f'no odometry has come yet (expected in frame {self._odom!r}, or {self._map!r} '
                'to pass through)')
            return f'{self._reset_note}; {reason}' if self._reset_note else reason
        if self.passthrough:
            return ''
        if self._correction is None:
            reason = self.missing_correction or (
                f'odometry is in frame {self._odom!r} and no localization pose has come yet: '
                f'set pose_topic (e.g. amcl_pose) or publish odometry in {self._map!r}')
            if self._pending:
                stamp, _, is_correction = self._pending[0]
                what = (f'a {self._map} -> {self._odom} correction' if is_correction else
                        'a localization pose')
                reason = (f'{what} at t={stamp:.3f} s waits for odometry at its '
                          f'stamp (newest odometry t={self._stamps[-1]:.3f} s)')
            return f'{self._reset_note}; {reason}' if self._reset_note else reason
        age_limit = self.params.max_correction_age
        if age_limit > 0.0:
            now = self._stamps[-1] if now is None else now
            age = now - self._correction_stamp
            if age > age_limit:
                return (f'the last localization pose (t={self._correction_stamp:.3f} s) is '
                        f'{age:.3f} s old, more than max_correction_age {age_limit} s')
        return ''


@dataclass(frozen=True)
class OdometryDrift:
    """
    A wheel-odometry error model for the simulator: scale error and yaw drift per metre.

    Each motion of the car (``before`` -> ``after``, map frame) is added to the odometry pose
    with its length scaled by ``1 + scale`` and its heading change grown by ``yaw_per_metre``
    times the length, so the odometry drifts from the truth as a real base's does.
    """

    scale: float = 0.0  # [1] relative error of the distance travelled
    yaw_per_metre: float = 0.0  # [rad/m] heading error per metre travelled

    def __post_init__(self):
        if not (math.isfinite(self.scale) and -0.5 < self.scale < 0.5):
            raise ValueError(f'odometry drift scale must lie in (-0.5, 0.5), got {self.scale!r}')
        if not math.isfinite(self.yaw_per_metre):
            raise ValueError(f'odometry yaw drift must be finite [rad/m], got '
                             f'{self.yaw_per_metre!r}')

    def advance(self, odom: Pose2, before: Pose2, after: Pose2) -> Pose2:
        """Return the odometry pose after the car moved from ``before`` to ``after``."""
        dx, dy, dyaw = compose(inverse(before), after)
        length = math.hypot(dx, dy)
        k = 1.0 + self.scale
        return compose(odom, (k * dx, k * dy, dyaw + self.yaw_per_metre * length))
