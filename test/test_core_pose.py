"""The map-frame pose: SE(2) maths, drift corrected by localization, delays and bad input."""

import math

from neurodyn_nav.core.pose import compose, interpolate, inverse, PoseEstimator, PoseParams
from neurodyn_nav.core.robot import wrap_angle
import numpy as np
import pytest


def _close(a, b, tol=1e-9):
    """Return True when two poses agree in position and in yaw (modulo 2 pi)."""
    return (abs(a[0] - b[0]) <= tol and abs(a[1] - b[1]) <= tol
            and abs(wrap_angle(a[2] - b[2])) <= tol)


def _random_pose(rng, scale=10.0):
    return (rng.uniform(-scale, scale), rng.uniform(-scale, scale), rng.uniform(-math.pi, math.pi))


def _arc(pose, v, w, dt):
    """Return the closed-form unicycle pose after driving (v, w) for dt from pose."""
    x, y, yaw = pose
    if abs(w) < 1e-12:
        return (x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw)
    return (x + v / w * (math.sin(yaw + w * dt) - math.sin(yaw)),
            y - v / w * (math.cos(yaw + w * dt) - math.cos(yaw)), wrap_angle(yaw + w * dt))


class _Drive:
    """A true path and its odometry: piecewise constant twists, biased in odometry."""

    def __init__(self, rng, *, true_start, odom_start=(0.0, 0.0, 0.0), scale=1.0, bias=0.0,
                 dt=0.02):
        self.rng, self.dt = rng, dt
        self.scale, self.bias = scale, bias
        self.t = 0.0
        self.true = true_start
        self.odom = odom_start
        self.twist = (1.0, 0.0)

    def step(self):
        """Advance one odometry period; return (t, true, odom) at its end."""
        if self.rng.random() < 0.05:
            self.twist = (self.rng.uniform(-1.0, 1.0), self.rng.uniform(-1.0, 1.0))
        self._last = (self.t, self.true, self.odom, self.twist)
        v, w = self.twist
        self.true = _arc(self.true, v, w, self.dt)
        self.odom = _arc(self.odom, self.scale * v, w + self.bias, self.dt)
        self.t += self.dt
        return self.t, self.true, self.odom

    def between(self, fraction):
        """Return (t, true, odom) a fraction of the way through the last period."""
        t, true, odom, (v, w) = self._last
        tau = fraction * self.dt
        return (t + tau, _arc(true, v, w, tau),
                _arc(odom, self.scale * v, w + self.bias, tau))


# --- SE(2) ---------------------------------------------------------------------------------------

def test_compose_inverse_identities():
    rng = np.random.default_rng(0)
    identity = (0.0, 0.0, 0.0)
    for _ in range(500):
        a, b, c = (_random_pose(rng) for _ in range(3))
        assert _close(compose(a, inverse(a)), identity)
        assert _close(compose(inverse(a), a), identity)
        assert _close(inverse(inverse(a)), a)
        assert _close(compose(compose(a, b), c), compose(a, compose(b, c)))
        assert _close(inverse(compose(a, b)), compose(inverse(b), inverse(a)))
        assert _close(compose(a, identity), a) and _close(compose(identity, a), a)
        assert -math.pi < compose(a, b)[2] <= math.pi
    # by hand: a quarter turn then one metre ahead
    assert _close(compose((1.0, 2.0, 0.5 * math.pi), (1.0, 0.0, 0.0)), (1.0, 3.0, 0.5 * math.pi))


def test_interpolate_follows_the_arc():
    rng = np.random.default_rng(1)
    for _ in range(300):
        a = _random_pose(rng)
        v, w, dt = rng.uniform(-2, 2), rng.uniform(-3, 3), rng.uniform(0.01, 0.5)
        b = _arc(a, v, w, dt)
        assert _close(interpolate(a, b, 0.0), a) and _close(interpolate(a, b, 1.0), b)
        for t in (0.1, 0.37, 0.5, 0.9, 1.2):
            assert _close(interpolate(a, b, t), _arc(a, v, w, t * dt), 1e-9)
    # left-invariant: a fixed change of frame commutes with interpolation
    d, a, b = _random_pose(rng), _random_pose(rng), _random_pose(rng)
    assert _close(interpolate(compose(d, a), compose(d, b), 0.3),
                  compose(d, interpolate(a, b, 0.3)))
    # a straight line, and the yaw taken the short way across +-pi
    assert _close(interpolate((0, 0, 0), (2, 0, 0), 0.25), (0.5, 0, 0))
    assert _close(interpolate((0, 0, 3.0), (0, 0, -3.0), 0.5), (0, 0, math.pi))
    with pytest.raises(ValueError, match='finite'):
        interpolate((0, 0, 0), (1, float('nan'), 0), 0.5)
    with pytest.raises(ValueError, match='finite'):
        interpolate((0, 0, 0), (1, 0, 0), float('inf'))


# --- the estimator -------------------------------------------------------------------------------

def test_drifting_odometry_is_corrected_exactly_after_each_localization():
    rng = np.random.default_rng(2)
    drive = _Drive(rng, true_start=(20.0, 5.0, 1.0), scale=1.03, bias=0.02)
    estimator = PoseEstimator()
    worst_before = 0.0
    corrections = 0
    for i in range(1, 1501):  # 30 s at 50 Hz
        t, true, odom = drive.step()
        assert estimator.add_odometry(t, *odom, frame='odom') is None
        if i % 50 == 0:  # localization once a second, stamped at this odometry
            pose = estimator.pose()
            if pose is not None:
                worst_before = max(worst_before, math.hypot(pose[0] - true[0],
                                                            pose[1] - true[1]))
            estimator.add_localization(t, *true)
            corrections += 1
            pose = estimator.pose()
            assert pose[3] == t
            assert _close(pose[:3], true, 1e-9)
    assert corrections == 30
    assert worst_before > 0.01  # the odometry did drift between corrections


def test_delayed_localization_uses_the_odometry_at_its_stamp():
    rng = np.random.default_rng(3)
    # a constant offset between odom and map: the correction is exact for ever after
    drive = _Drive(rng, true_start=(3.0, -4.0, -2.0), odom_start=(0.0, 0.0, 0.0))
    estimator = PoseEstimator(PoseParams(history=2.0))
    past = []
    for _ in range(100):
        t, true, odom = drive.step()
        estimator.add_odometry(t, *odom, frame='odom')
        past.append(drive.between(rng.uniform(0.0, 1.0)))
    for stamp, true_then, _ in (past[-30], past[-7], past[-1]):  # 0.6 s, 0.14 s, 0.02 s late
        estimator.add_localization(stamp, *true_then)
        pose = estimator.pose()
        assert _close(pose[:3], drive.true, 1e-9)
    # drifting odometry: the correction maps the odometry at the stamp onto the truth then
    drive = _Drive(rng, true_start=(3.0, -4.0, -2.0), scale=0.97, bias=-0.05)
    estimator = PoseEstimator()
    for _ in range(100):
        t, true, odom = drive.step()
        estimator.add_odometry(t, *odom, frame='odom')
        if _ == 80:
            stamp, true_then, odom_then = drive.between(0.43)
    estimator.add_localization(stamp, *true_then)
    assert _close(compose(estimator.correction, odom_then), true_then, 1e-9)
    expected = compose(true_then, compose(inverse(odom_then), drive.odom))
    assert _close(estimator.pose()[:3], expected, 1e-9)
    assert estimator.correction_stamp == stamp


def test_localization_ahead_of_the_odometry_waits_for_it():
    rng = np.random.default_rng(4)
    drive = _Drive(rng, true_start=(1.0, 1.0, 0.3), odom_start=(5.0, 0.0, 0.0))
    estimator = PoseEstimator(PoseParams(tolerance=0.1))
    for _ in range(20):
        t, _, odom = drive.step()
        estimator.add_odometry(t, *odom, frame='odom')
    t, true, odom = drive.step()  # the localizer sees this instant before the odometry does
    assert estimator.add_localization(t - 0.01, *drive.between(0.5)[1]) is None
    assert estimator.pose() is None and 'waits for odometry' in estimator.why_not
    estimator.add_odometry(t, *odom, frame='odom')
    assert _close(estimator.pose()[:3], true, 1e-9)
    # too far ahead: refused, the correction in use holds
    correction = estimator.correction
    with pytest.raises(ValueError, match='newer than the newest odometry'):
        estimator.add_localization(t + 0.5, 0.0, 0.0, 0.0)
    assert estimator.correction == correction
    # a waiting pose whose odometry comes only after a pause longer than the history: dropped
    stamp = drive.t + 0.05
    assert estimator.add_localization(stamp, 0.0, 0.0, 0.0) is None
    report = estimator.add_odometry(stamp + 5.0, *odom, frame='odom')
    assert 'beyond the history: dropped' in report
    assert estimator.correction == correction


def test_old_future_and_non_finite_localizations_are_refused_safely():
    estimator = PoseEstimator(PoseParams(history=1.0, tolerance=0.05))
    with pytest.raises(ValueError, match='no odometry has come yet'):
        estimator.add_localization(1.0, 0.0, 0.0, 0.0)
    for i in range(100):
        estimator.add_odometry(i * 0.05, i * 0.05, 0.0, 0.0, frame='odom')
    # before the first localization: no pose, and the reason names the way out
    assert estimator.pose() is None
    assert estimator.why_not == ("odometry is in frame 'odom' and no localization pose has "
                                 'come yet: set pose_topic (e.g. amcl_pose) or publish odometry '
                                 "in 'map'")
    estimator.add_localization(4.0, 10.0, 0.0, 0.0)
    good = estimator.pose()
    assert _close(good[:3], (10.95, 0.0, 0.0))
    cases = [
        ((2.0, 0.0, 0.0, 0.0), 'older than the odometry it corrects'),
        ((3.97, 0.0, 0.0, 0.0), 'older than the correction in use'),
        ((5.2, 0.0, 0.0, 0.0), 'newer than the newest odometry'),
        ((4.5, float('nan'), 0.0, 0.0), 'must be finite'),
        ((float('inf'), 0.0, 0.0, 0.0), 'must be finite'),
    ]
    for args, phrase in cases:
        with pytest.raises(ValueError, match=phrase):
            estimator.add_localization(*args)
        assert estimator.pose() == good  # the correction in use holds
    with pytest.raises(ValueError, match='finite'):
        estimator.add_odometry(5.0, 0.0, float('nan'), 0.0, frame='odom')
    with pytest.raises(ValueError, match="frame 'base_link'"):
        estimator.add_odometry(5.0, 0.0, 0.0, 0.0, frame='base_link')
    assert estimator.pose() == good


def test_a_clock_jumping_back_clears_history_and_correction():
    estimator = PoseEstimator(PoseParams(tolerance=0.05))
    for i in range(1, 101):
        estimator.add_odometry(10.0 + i * 0.02, i * 0.02, 0.0, 0.0, frame='odom')
    estimator.add_localization(11.0, 5.0, 5.0, 0.0)
    assert estimator.pose() is not None
    # a little back (reordered): dropped, nothing cleared
    report = estimator.add_odometry(11.99, 0.0, 0.0, 0.0, frame='odom')
    assert 'dropped' in report and estimator.pose() is not None
    # far back: a simulator reset
    report = estimator.add_odometry(0.5, 0.0, 0.0, 0.0, frame='odom')
    assert 'went back' in report and 'cleared' in report
    assert estimator.correction is None and estimator.pose() is None
    assert 'went back' in estimator.why_not and 'no localization pose' in estimator.why_not
    with pytest.raises(ValueError, match='newer than the newest odometry'):
        estimator.add_localization(11.0, 5.0, 5.0, 0.0)  # from before the reset
    estimator.add_odometry(0.6, 1.0, 0.0, 0.0, frame='odom')
    estimator.add_localization(0.6, 2.0, 2.0, 0.5)
    assert _close(estimator.pose()[:3], (2.0, 2.0, 0.5)) and estimator.why_not == ''


def test_passthrough_when_odometry_is_in_map():
    estimator = PoseEstimator()
    assert estimator.pose() is None and 'no odometry has come yet' in estimator.why_not
    estimator.add_odometry(1.0, 3.0, 4.0, 0.5, frame='map')
    assert estimator.passthrough and estimator.pose() == (3.0, 4.0, 0.5, 1.0)
    estimator.add_odometry(1.1, 3.1, 4.0, 7.0, frame='/map')  # a ROS 1 style name
    assert _close(estimator.pose()[:3], (3.1, 4.0, wrap_angle(7.0)))
    with pytest.raises(ValueError, match='no correction is needed'):
        estimator.add_localization(1.1, 0.0, 0.0, 0.0)
    # a stray message in the other frame is refused, the history kept
    with pytest.raises(ValueError, match="in frame 'odom', while the odometry in use is in"):
        estimator.add_odometry(1.2, 0.0, 0.0, 0.0, frame='odom')
    assert _close(estimator.pose()[:3], (3.1, 4.0, wrap_angle(7.0)))
    # once the frame in use has been silent for the history, switching frames starts over
    report = estimator.add_odometry(3.2, 0.0, 0.0, 0.0, frame='odom')
    assert 'frame changed' in report and estimator.pose() is None
    custom = PoseEstimator(PoseParams(map_frame='world', odom_frame='wheel_odom'))
    custom.add_odometry(0.0, 1.0, 2.0, 0.0, frame='world')
    assert custom.pose() == (1.0, 2.0, 0.0, 0.0)


def test_correction_age_and_history_bound():
    estimator = PoseEstimator(PoseParams(history=0.5, max_correction_age=2.0))
    for i in range(0, 101):
        estimator.add_odometry(i * 0.01, 0.0, 0.0, 0.0, frame='odom')
    estimator.add_localization(1.0, 1.0, 0.0, 0.0)
    assert estimator.pose(now=2.9) is not None
    assert estimator.pose(now=3.1) is None and 'max_correction_age' in estimator.why_not
    for i in range(101, 400):
        estimator.add_odometry(i * 0.01, 0.0, 0.0, 0.0, frame='odom')
    assert estimator.pose() is None  # now = the newest odometry, 3.99 s
    assert estimator.odometry_at(3.0) is None  # beyond the 0.5 s history
    assert estimator.odometry_at(3.6) is not None
    never = PoseEstimator(PoseParams(max_correction_age=0.0))
    never.add_odometry(0.0, 0.0, 0.0, 0.0, frame='odom')
    never.add_localization(0.0, 1.0, 0.0, 0.0)
    assert never.pose(now=1e6) is not None  # 0: holds until the next


@pytest.mark.parametrize('kwargs, phrase', [
    ({'history': 0.0}, 'history'),
    ({'history': float('inf')}, 'history'),
    ({'max_correction_age': -1.0}, 'max_correction_age'),
    ({'tolerance': float('nan')}, 'tolerance'),
    ({'map_frame': ''}, 'map_frame'),
    ({'odom_frame': None}, 'odom_frame'),
])
def test_bad_params_raise(kwargs, phrase):
    with pytest.raises(ValueError, match=phrase):
        PoseParams(**kwargs)


def test_odometry_drift_grows_with_distance_and_localization_removes_it():
    """A drifting odometry, corrected by an exact localization pose, gives the true pose."""
    from neurodyn_nav.core.pose import OdometryDrift
    drift = OdometryDrift(scale=0.02, yaw_per_metre=0.01)
    true, odom = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    estimator = PoseEstimator()
    for i in range(1, 201):  # 20 m along an arc, 0.1 m a step
        new = compose(true, (0.1, 0.0, 0.01))
        odom, true = drift.advance(odom, true, new), new
        estimator.add_odometry(i * 0.01, *odom, frame='odom')
        if i == 150:
            estimator.add_localization(i * 0.01, *true)
    assert math.hypot(odom[0] - true[0], odom[1] - true[1]) > 0.3  # it drifted
    x, y, yaw, _ = estimator.pose()
    off = math.hypot(x - true[0], y - true[1])  # the 5 m of drift since the correction only
    assert off < 0.2 and off < 0.5 * math.hypot(odom[0] - true[0], odom[1] - true[1])
    estimator.add_localization(2.0, *true)
    x, y, yaw, _ = estimator.pose()
    assert math.hypot(x - true[0], y - true[1]) < 1e-9
    assert OdometryDrift().advance((1.0, 2.0, 0.3), true, compose(true, (0.5, 0.1, 0.2))) == \
        pytest.approx(compose((1.0, 2.0, 0.3), (0.5, 0.1, 0.2)))
    with pytest.raises(ValueError, match='scale'):
        OdometryDrift(scale=0.7)


# --- the correction itself (TF's map -> odom) ----------------------------------------------------

def test_a_correction_given_as_it_is_gives_the_true_pose_at_its_stamp():
    """A correction truth * inverse(odometry) at a stamp: the pose is the truth there."""
    rng = np.random.default_rng(5)
    drive = _Drive(rng, true_start=(20.0, 5.0, 1.0), odom_start=(-3.0, 2.0, -0.4), scale=1.03,
                   bias=0.02)
    estimator = PoseEstimator()
    worst_between = 0.0
    for i in range(1, 1001):  # 20 s at 50 Hz, a correction every fifth odometry (10 Hz)
        t, true, odom = drive.step()
        estimator.add_odometry(t, *odom, frame='odom')
        if i % 5 == 0:
            correction = compose(true, inverse(odom))
            assert estimator.add_correction(t, *correction) == pytest.approx(correction)
            assert estimator.correction_stamp == t
            pose = estimator.pose()
            assert pose[3] == t and _close(pose[:3], true, 1e-9)
        elif estimator.pose() is not None:
            x, y, _, _ = estimator.pose()
            worst_between = max(worst_between, math.hypot(x - true[0], y - true[1]))
    assert 0.0 < worst_between < 0.01  # the drift of 0.1 s, not more


def test_a_correction_follows_the_ordering_rules_of_a_localization():
    """Out of order and too far ahead refused, a little ahead waits; no odometry needed."""
    estimator = PoseEstimator(PoseParams(history=1.0, tolerance=0.05))
    # before any odometry: taken (it needs no odometry at its stamp)
    turned = (10.0, 0.0, 0.5 * math.pi)
    assert estimator.add_correction(0.5, *turned) == turned
    assert estimator.pose() is None and 'no odometry has come yet' in estimator.why_not
    for i in range(1, 101):
        estimator.add_odometry(i * 0.05, i * 0.05, 0.0, 0.0, frame='odom')
    assert _close(estimator.pose()[:3], (10.0, 5.0, 0.5 * math.pi))
    good = estimator.pose()
    cases = [
        ((0.4, 0.0, 0.0, 0.0), 'older than the correction in use'),
        ((5.2, 0.0, 0.0, 0.0), 'newer than the newest odometry'),
        ((5.0, float('nan'), 0.0, 0.0), 'must be finite'),
        ((float('inf'), 0.0, 0.0, 0.0), 'must be finite'),
    ]
    for args, phrase in cases:
        with pytest.raises(ValueError, match=phrase):
            estimator.add_correction(*args)
        assert estimator.pose() == good  # the correction in use holds
    # older than the odometry history (kept from 4.0 s), newer than the one in use: taken
    assert estimator.add_correction(1.0, 0.0, 1.0, 0.0) == (0.0, 1.0, 0.0)
    assert _close(estimator.pose()[:3], (5.0, 1.0, 0.0))
    # a localization pose older than the correction in use is out of order too
    estimator.add_correction(4.6, 0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match='older than the correction in use'):
        estimator.add_localization(4.5, 0.0, 0.0, 0.0)
    # a little ahead of the odometry: waits, the correction in use holds until it is due
    assert estimator.add_correction(5.03, 0.0, 2.0, 0.0) is None
    assert _close(estimator.pose()[:3], (5.0, 1.0, 0.0))
    estimator.add_odometry(5.02, 5.02, 0.0, 0.0, frame='odom')
    assert _close(estimator.pose()[:3], (5.02, 1.0, 0.0))
    estimator.add_odometry(5.04, 5.04, 0.0, 0.0, frame='odom')
    assert _close(estimator.pose()[:3], (5.04, 2.0, 0.0)) and estimator.correction_stamp == 5.03
    # a stream dated ahead (AMCL's transform_tolerance): each applies when the odometry is due
    for k in range(1, 4):
        assert estimator.add_correction(5.04 + 0.01 * k, 0.0, 2.0 + k, 0.0) is None
    for k, y in ((1, 3.0), (2, 4.0), (3, 5.0)):
        estimator.add_odometry(5.04 + 0.01 * k, 5.0, 0.0, 0.0, frame='odom')
        assert _close(estimator.pose()[:3], (5.0, y, 0.0))
    # a waiting correction is applied even after a pause longer than the history
    assert estimator.add_correction(5.1, 0.0, 3.0, 0.0) is None
    assert estimator.add_odometry(8.0, 8.0, 0.0, 0.0, frame='odom') is None
    assert _close(estimator.pose()[:3], (8.0, 3.0, 0.0))


def test_a_correction_waits_names_itself_and_the_caller_names_the_sources():
    """why_not: the waiting correction, and the caller's words for a missing source."""
    estimator = PoseEstimator(PoseParams(tolerance=0.1))
    estimator.missing_odometry = 'no TF odom -> base_link yet'
    estimator.missing_correction = 'no TF map -> odom yet'
    assert estimator.pose() is None and estimator.why_not == 'no TF odom -> base_link yet'
    estimator.add_odometry(1.0, 0.0, 0.0, 0.0, frame='odom')
    assert estimator.pose() is None and estimator.why_not == 'no TF map -> odom yet'
    estimator.add_correction(1.05, 1.0, 0.0, 0.0)
    assert estimator.pose() is None
    assert estimator.why_not.startswith('a map -> odom correction at t=1.050 s waits for odometry')
    estimator.add_odometry(1.05, 0.5, 0.0, 0.0, frame='odom')
    assert estimator.pose() == (1.5, 0.0, 0.0, 1.05) and estimator.why_not == ''
    # odometry in map passes through: a correction is refused, as a localization pose
    passthrough = PoseEstimator()
    passthrough.add_odometry(1.0, 3.0, 4.0, 0.5, frame='map')
    with pytest.raises(ValueError, match='no correction is needed'):
        passthrough.add_correction(1.0, 0.0, 0.0, 0.0)
    assert passthrough.pose() == (3.0, 4.0, 0.5, 1.0)
