"""Path reference, the two tracking controllers, the readings of the paper, and study 4.2."""

import math

from neurodyn_nav.core.robot import CarParams, CarState, step
from neurodyn_nav.core.tracking import error_dynamics, linearised_poles, PathReference, \
    TrackingController, TrackingParams
from neurodyn_nav.figures.study42 import lattice_poses, off_path_run, run_study, \
    simulate, study_path, unconstrained_car
import numpy as np
import pytest

L_PATH = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 1.0, math.pi / 4],
                   [4.0, 2.0, math.pi / 4]])


def _line(length=40, y=0.0):
    return np.array([[float(x), y, 0.0] for x in range(int(length) + 1)])


@pytest.fixture(scope='module')
def study_project():
    return run_study(car=CarParams())


@pytest.fixture(scope='module')
def study_free():
    return run_study(car=unconstrained_car())


# ---------------------------------------------------------------- the path reference

def test_polyline_geometry_and_sampling():
    ref = PathReference(L_PATH)
    assert ref.length == pytest.approx(2.0 + 2.0 * math.sqrt(2.0))
    assert ref.sample(0.5) == pytest.approx((0.5, 0.0, 0.0, 0.0))
    x, y, yaw, phi = ref.sample(2.0)  # a vertex belongs to the segment leaving it
    assert (x, y, yaw, phi) == pytest.approx((2.0, 0.0, math.pi / 4, 0.0))
    assert ref.sample(2.0 + math.sqrt(2.0))[:2] == pytest.approx((3.0, 1.0))
    assert ref.sample(-1.0)[:2] == pytest.approx((-1.0, 0.0))  # extended before the start
    assert ref.end == (4.0, 2.0)
    assert ref.project(1.3, 0.4) == pytest.approx(1.3)


def test_lateral_error_sign_and_extensions():
    ref = PathReference(L_PATH)
    left = ref.locate(1.0, 0.3)
    assert left.lateral_error == pytest.approx(0.3)  # left of the path is positive (REP 103)
    assert ref.locate(1.0, -0.2).lateral_error == pytest.approx(-0.2)
    behind = ref.locate(-2.0, 0.5)
    assert behind.s == pytest.approx(-2.0)
    assert behind.lateral_error == pytest.approx(0.5)
    beyond = ref.locate(6.0, 2.0)
    assert beyond.s > ref.length
    assert beyond.lateral_error == pytest.approx(-math.sqrt(2.0))


def test_projection_s_is_monotone_along_the_path(study_free):
    ref = PathReference(study_path())
    # along the polyline itself, densely, with the hint as the controller uses it
    s_prev = -1.0
    hint = 0.0
    for s in np.linspace(0.0, ref.length, 2000):
        x, y, _, _ = ref.sample(s)
        got = ref.project(x, y, s_hint=hint)
        assert got == pytest.approx(s, abs=1e-9)
        assert got >= s_prev - 1e-9
        s_prev = hint = got
    # along the robot's closed-loop trajectory (off the path at the corners)
    series = study_free['neural']['series']
    assert np.all(np.diff(series['s']) >= -1e-9)


def test_lateral_error_is_continuous_across_corners_and_heading_steps():
    ref = PathReference(L_PATH)
    rng = np.random.default_rng(3)
    for y0 in (-0.6, -0.2, 0.0, 0.2, 0.6):  # straight sweeps past the corner at (2, 0)
        xs = np.linspace(1.0, 3.5, 2501)
        errs = [ref.locate(x, y0 + 0.1 * (x - 1.0)).lateral_error for x in xs]
        step_len = math.hypot(xs[1] - xs[0], 0.1 * (xs[1] - xs[0]))
        assert np.max(np.abs(np.diff(errs))) <= step_len + 1e-9  # 1-Lipschitz: no jump
    # random walk near the corner: signed distance stays 1-Lipschitz
    p = np.array([2.0, -0.3])
    prev = ref.locate(*p).lateral_error
    for _ in range(2000):
        q = p + rng.normal(scale=0.01, size=2)
        e = ref.locate(*q).lateral_error
        assert abs(e - prev) <= np.linalg.norm(q - p) + 1e-9
        p, prev = q, e
    # on the path the reference heading steps by the turn angle at the vertex
    before = ref.locate(2.0 - 1e-6, 0.0)
    after = ref.locate(2.0 + 1e-6, 0.0)
    assert after.yaw_d - before.yaw_d == pytest.approx(math.pi / 4)
    assert after.lateral_error == pytest.approx(0.0, abs=1e-6)


def test_outside_of_a_corner_is_a_zero_radius_arc():
    ref = PathReference(L_PATH)
    corner = np.array([2.0, 0.0])
    # outside of the left turn: right of the path, past the vertex; the nearest point is the vertex
    yaws = []
    for angle in np.linspace(-math.pi / 2 + 1e-3, -math.pi / 4 - 1e-3, 50):
        p = corner + 0.5 * np.array([math.cos(angle), math.sin(angle)])
        point = ref.locate(*p)
        assert point.s == pytest.approx(2.0)
        assert point.lateral_error == pytest.approx(-0.5)
        assert point.yaw_d == pytest.approx(angle + math.pi / 2)  # tangent of the arc
        yaws.append(point.yaw_d)
    assert yaws[0] == pytest.approx(0.0, abs=2e-3)
    assert yaws[-1] == pytest.approx(math.pi / 4, abs=2e-3)


def test_single_pose_is_the_line_along_its_yaw():
    ref = PathReference(np.array([[1.0, 1.0, math.pi / 2]]))
    assert ref.length == 0.0
    point = ref.locate(0.0, 0.5)
    assert point.s == pytest.approx(-0.5)
    assert point.lateral_error == pytest.approx(1.0)
    assert point.yaw_d == pytest.approx(math.pi / 2)


def test_duplicate_poses_are_merged():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    ref = PathReference(poses)
    assert len(ref.points) == 3
    assert ref.length == pytest.approx(2.0)


def test_reverse_segments_and_cusps_are_detected():
    # forward 3 cells along +x, then back 2 cells (the car keeps facing +x)
    poses = lattice_poses('SSSss', start=(0, 0, 0))
    assert poses[-1, :2] == pytest.approx([1.0, 0.0])
    ref = PathReference(poses)
    assert ref.num_runs == 2
    assert ref.run_range(0) == pytest.approx((0.0, 3.0, 1))
    assert ref.run_range(1) == pytest.approx((3.0, 5.0, -1))
    point = ref.locate(2.5, 0.2, run=1)
    assert point.direction == -1
    assert point.yaw_d == pytest.approx(0.0)  # the car's heading, not the travel direction
    assert point.lateral_error == pytest.approx(0.2)
    assert PathReference(poses, allow_reverse=False).num_runs == 1


@pytest.mark.parametrize('poses', [np.zeros((0, 3)), np.zeros((3, 2)),
                                   np.array([[0.0, float('nan'), 0.0]])])
def test_invalid_poses_raise(poses):
    with pytest.raises(ValueError):
        PathReference(poses)


@pytest.mark.parametrize('kwargs', [{'kind': 'pid'}, {'gain_reading': 'x'},
                                    {'beta1_reading': 'x'}, {'A1': 0.0}, {'v_d': -1.0},
                                    {'cos_min': 1.0}, {'replan_blend': -1.0}])
def test_invalid_tracking_params_raise(kwargs):
    with pytest.raises(ValueError):
        TrackingParams(**kwargs)


# ---------------------------------------------------------------- decisions, one test each

def test_decision_sign_conventions_match_the_error_dynamics():
    """e1 = -ex sin(theta_d) + ey cos(theta_d) (eqn 9, REP 103) and e_theta = yaw - theta_d."""
    car = unconstrained_car()
    dt = 1e-3
    series = simulate(_line(20), TrackingParams(kind='conventional'), car, dt=dt,
                      start=CarState(0.0, 0.8, 0.4, 0.1), t_max=10.0)
    e1, eth, phi, u1 = (series[k] for k in ('lateral_error', 'heading_error', 'phi', 'u1'))
    assert e1[0] == pytest.approx(0.8) and eth[0] == pytest.approx(0.4)
    # de1/dt = u1 sin(e_theta), de_theta/dt = u1 tan(phi) / l (trapezoidal, O(dt^2))
    de1 = np.diff(e1) / dt
    assert np.max(np.abs(de1 - u1[:-1] * 0.5 * (np.sin(eth[1:]) + np.sin(eth[:-1])))) < 1e-4
    deth = np.diff(eth) / dt
    tan_mid = 0.5 * (np.tan(phi[1:]) + np.tan(phi[:-1])) / car.wheelbase
    assert np.max(np.abs(deth - u1[:-1] * tan_mid)) < 1e-3
    assert abs(e1[-1]) < 1e-3  # and with these signs the loop converges


@pytest.mark.parametrize('reading', ['derived', 'literal'])
def test_decision_beta1_reading(reading):
    """Derived: u1 on beta1 and 1/l^2 make d(e3)/dt = u1 (a1 e1 + a2 e2 + a3 e3) exact."""
    car = CarParams(wheelbase=2.0, phi_max=1.4, phi_rate_max=1e3)
    prm = TrackingParams(kind='conventional', v_d=0.5, beta1_reading=reading)
    rng = np.random.default_rng(7)
    ell = car.wheelbase
    residuals = []
    for _ in range(200):
        e1, eth, phi = rng.uniform(-1.0, 1.0), rng.uniform(-1.2, 1.2), rng.uniform(-1.0, 1.0)
        de1, deth, dphi, _, _ = error_dynamics(prm, car, np.array([e1, eth, phi, 0.0, 0.0]))
        e2 = math.sin(eth)
        e3 = math.cos(eth) * math.tan(phi) / ell
        # d/dt [cos(e_theta) tan(phi) / l], exactly
        de3 = (-math.sin(eth) * deth * math.tan(phi) + math.cos(eth) * dphi / math.cos(phi) ** 2) \
            / ell
        residuals.append(de3 - prm.v_d * (prm.a1 * e1 + prm.a2 * e2 + prm.a3 * e3))
    if reading == 'derived':
        assert np.max(np.abs(residuals)) < 1e-12
    else:
        # the printed (8), (12) leave (1/l - u1/l^2) sin(e_theta) tan(phi)^2 uncancelled
        assert np.max(np.abs(residuals)) > 0.1
        l1_u1 = TrackingParams(kind='conventional', beta1_reading='literal')
        unit = CarParams(phi_max=1.4)
        z = np.array([0.3, 0.7, 0.8, 0.0, 0.0])
        assert error_dynamics(l1_u1, unit, z) == pytest.approx(
            error_dynamics(TrackingParams(kind='conventional'), unit, z), abs=1e-12)


def test_decision_unit_dc_neural_is_the_conventional_in_steady_state():
    """k_i = A_i: with v1, v2 at their steady state the two controllers command the same u2."""
    car = CarParams(phi_max=1.0)
    rng = np.random.default_rng(11)
    prm = TrackingParams()
    for _ in range(50):
        e1, eth, phi = rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-0.9, 0.9)
        z = np.array([e1, eth, phi, eth / prm.A1, math.tan(phi) / prm.A2])
        neural = error_dynamics(prm, car, z)[2]
        conventional = error_dynamics(TrackingParams(kind='conventional'), car, z)[2]
        assert neural == pytest.approx(conventional, rel=1e-12, abs=1e-12)
        literal = error_dynamics(TrackingParams(gain_reading='literal'), car, z)[2]
        assert abs(literal - conventional) > 1e-3 or abs(eth) + abs(phi) < 0.05


def test_decision_gain_reading_stability():
    """The printed k_i / A_i = 0.05 is unstable; unit DC gain (k_i = A_i) is stable."""
    car = CarParams()
    conventional = np.sort_complex(linearised_poles(TrackingParams(kind='conventional'), car))
    assert conventional[2:] == pytest.approx([-2 - 1j, -2 + 1j, -1], abs=1e-6)
    assert np.max(linearised_poles(TrackingParams(), car).real) < -0.5
    assert np.max(linearised_poles(TrackingParams(gain_reading='input_scaled'), car).real) < 0
    assert np.max(linearised_poles(TrackingParams.literal(), car).real) > 0.5
    assert np.max(linearised_poles(TrackingParams(gain_reading='literal'), car).real) > 0.5


@pytest.mark.parametrize('car', [CarParams(), unconstrained_car()])
def test_decision_gain_reading_convergence(car):
    chosen = off_path_run(TrackingParams(), car, offset=0.5, heading_error=0.0)
    assert chosen['settle_s'] < 5.0
    assert abs(chosen['lateral_error'][-1]) < 1e-6
    literal = off_path_run(TrackingParams.literal(), car, offset=0.5, heading_error=0.0)
    assert literal['settle_s'] == math.inf
    assert np.max(np.abs(literal['lateral_error'])) > 0.8  # it grows from 0.5 m


def test_decision_corners_step_theta_d_and_the_conventional_u2(study_free):
    """Sharp corners: the conventional u2 jumps at each turn, the neural one does not."""
    conv = study_free['conventional']['series']
    neural = study_free['neural']['series']
    for series in (conv, neural):
        assert np.max(np.abs(np.diff(series['lateral_error']))) < 0.011  # e1 continuous
    assert np.max(np.abs(np.diff(conv['heading_error']))) > 0.7  # theta_d steps 45 deg
    conv_jumps = np.abs(np.diff(conv['u2_raw']))
    assert np.sum(conv_jumps > 3.0) >= 4  # at least one jump per turn
    assert np.max(np.abs(np.diff(neural['u2_raw']))) < 1.0


@pytest.mark.parametrize('guard', [True, False])
def test_decision_heading_guard(guard):
    """Facing away from the path (180 deg) eqn (8) is singular; the guard turns the car back."""
    prm = TrackingParams(heading_guard=guard)
    run = off_path_run(prm, CarParams(), offset=2.0, heading_error=math.pi - 0.05, length=60)
    if guard:
        assert run['settle_s'] < 40.0
    else:
        assert run['settle_s'] == math.inf


def test_decision_steer_taper_keeps_the_applied_u2_continuous():
    car = CarParams()
    series = {}
    for taper in (10.0, 0.0):
        series[taper] = simulate(study_path(), TrackingParams(steer_taper=taper), car, dt=0.01)
    tapered = np.max(np.abs(np.diff(series[10.0]['u2'])))
    hard = np.max(np.abs(np.diff(series[0.0]['u2'])))
    assert tapered < 0.8
    assert hard > 1.5  # u2 drops to zero in one step when phi reaches the limit
    for s in series.values():
        assert np.max(np.abs(s['phi'])) <= car.phi_max + 1e-12


@pytest.mark.parametrize('blend', [1.0, 0.0])
def test_decision_replan_blend(blend):
    """Replacing the path by one 0.3 m to the side steps e1; the fade-in keeps u2 continuous."""
    car = unconstrained_car()
    controller = TrackingController(TrackingParams(replan_blend=blend), car)
    controller.set_path(_line(30))
    state = CarState(0.0, 0.0, 0.0)
    u2 = []
    for k in range(1500):
        if k == 500:
            before = controller.neural_states
            controller.set_path(_line(30, y=0.3)[5:])
            assert controller.neural_states == before  # v1, v2 kept across the replacement
        cmd = controller.command(state, 0.01)
        u2.append(cmd.u2_raw)
        state = step(state, cmd.u1, cmd.u2, 0.01, car)
    assert abs(state.y - 0.3) < 0.01  # converges to the new path either way
    jump = np.max(np.abs(np.diff(u2)))
    if blend > 0.0:
        assert jump < 0.1
    else:
        assert jump > 1.0  # a1 * 0.3 m = 1.5 rad/s in one step


def test_reverse_run_and_cusp_are_tracked():
    car = CarParams()
    # 8 cells forward, then 6 cells back along the same line (lattice motions)
    poses = lattice_poses('S' * 8 + 's' * 6, start=(0, 0, 0))
    series = simulate(poses, TrackingParams(), car, dt=0.01, start=CarState(0.0, 0.3, 0.0))
    assert series['done']
    assert np.min(series['u1']) < 0.0 and np.max(series['u1']) > 0.0
    assert math.hypot(series['x'][-1] - 2.0, series['y'][-1]) < 0.1
    # backwards from an offset: the derived sign handling converges
    back = np.array([[float(-x), 0.0, 0.0] for x in range(31)])
    series = simulate(back, TrackingParams(), car, dt=0.01, start=CarState(0.0, 0.5, 0.0))
    assert np.all(series['u1'][:-1] < 0.0)
    assert abs(series['lateral_error'][-1]) < 0.01


def test_done_at_the_end_and_empty_path():
    car = CarParams()
    controller = TrackingController(TrackingParams(), car)
    cmd = controller.command(CarState(0.0, 0.0, 0.0), 0.01)
    assert (cmd.u1, cmd.u2, cmd.done) == (0.0, 0.0, False)
    controller.set_path(np.zeros((0, 3)))
    assert controller.path is None
    controller.set_path(_line(3))
    state = CarState(0.0, 0.0, 0.0)
    for _ in range(400):
        cmd = controller.command(state, 0.01)
        if cmd.done:
            break
        state = step(state, cmd.u1, cmd.u2, 0.01, car)
    assert cmd.done and cmd.u1 == 0.0 and cmd.u2 == 0.0
    assert state.x == pytest.approx(3.0, abs=0.06)
    assert controller.command(state, 0.01).done  # latched until a new path
    with pytest.raises(ValueError):
        controller.command(state, -0.01)


def test_replanning_every_cycle_from_the_present_location():
    """The runner's pattern: each 0.1 s a new path starting at the robot's nearest cell."""
    car = CarParams()
    poses = study_path()
    reference = PathReference(poses)
    controller = TrackingController(TrackingParams(), car)
    state = CarState(2.0, 2.0, 0.0)
    errors, u2 = [], []
    for k in range(6000):
        if k % 10 == 0:
            near = int(np.argmin(np.hypot(poses[:, 0] - round(state.x),
                                          poses[:, 1] - round(state.y))))
            controller.set_path(poses[near:])
        cmd = controller.command(state, 0.01)
        if cmd.done:
            break
        errors.append(reference.locate(state.x, state.y).lateral_error)
        u2.append(cmd.u2_raw)
        state = step(state, cmd.u1, cmd.u2, 0.01, car)
    assert cmd.done
    assert math.hypot(state.x - 25.0, state.y - 25.0) < 0.5
    assert np.max(np.abs(errors)) < 1.25
    assert np.max(np.abs(np.diff(u2))) < 1.0  # smooth although the plan changes every cycle


# ---------------------------------------------------------------- study 4.2

def test_study_path_is_a_planner_like_staircase():
    poses = study_path()
    assert poses[0] == pytest.approx([2.0, 2.0, 0.0])
    assert poses[-1, :2] == pytest.approx([25.0, 25.0])
    hops = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert np.all((hops >= 1.0) & (hops <= math.sqrt(2.0) + 1e-12))  # about one cell apart
    bins = poses[:, 2] / (math.pi / 12)
    assert bins == pytest.approx(np.round(bins))  # headings in multiples of 15 degrees
    chords = np.arctan2(*np.diff(poses[:, :2], axis=0).T[::-1])
    turns = np.abs(np.diff(chords))
    assert np.sum(turns > 0.1) >= 4  # several (here four) 45 degree turns


def test_study_both_controllers_nearly_overlap_the_path(study_project, study_free):
    for kind in ('neural', 'conventional'):
        project = study_project[kind]['metrics']
        free = study_free[kind]['metrics']
        assert project['done'] and free['done']
        # the project's car turns at most 15 deg per metre: it cannot take a 45 deg corner
        assert project['max_lateral_error'] < 1.25
        assert project['rms_lateral_error'] < 0.75
        # with the paper's (unlimited) steering the paths nearly overlap
        assert free['max_lateral_error'] < 0.35
        assert free['rms_lateral_error'] < 0.15


@pytest.mark.parametrize('which', ['project', 'free'])
def test_study_neural_command_is_smoother_at_comparable_error(which, study_project, study_free):
    study = study_project if which == 'project' else study_free
    neural = study['neural']['metrics']
    conventional = study['conventional']['metrics']
    assert conventional['max_du2_ds'] >= 10.0 * neural['max_du2_ds']
    assert neural['rms_lateral_error'] <= 1.5 * conventional['rms_lateral_error']
    assert neural['tv_u2'] < conventional['tv_u2']


def test_study_smoothness_scales_as_a_jump_for_the_conventional_only():
    """The conventional u2 is discontinuous (max |du2/ds| ~ 1/dt); the neural one is not."""
    car = unconstrained_car()
    fine = run_study(car=car, dt=0.005)
    coarse = run_study(car=car, dt=0.02)
    conv_ratio = (fine['conventional']['metrics']['max_du2_ds']
                  / coarse['conventional']['metrics']['max_du2_ds'])
    neural_ratio = fine['neural']['metrics']['max_du2_ds'] / coarse['neural']['metrics'][
        'max_du2_ds']
    assert conv_ratio == pytest.approx(4.0, rel=0.1)
    assert neural_ratio == pytest.approx(1.0, abs=0.15)


@pytest.mark.parametrize('offset, heading', [(2.0, math.pi / 4), (2.0, -math.pi / 4),
                                             (-2.0, math.pi / 4), (-2.0, -math.pi / 4)])
def test_off_path_start_converges_with_the_neural_controller(offset, heading):
    run = off_path_run(TrackingParams(), CarParams(), offset=offset, heading_error=heading)
    assert run['settle_s'] < 15.0  # |e1| < 5 cm for good after at most 15 m
    assert abs(run['lateral_error'][-1]) < 1e-3
    assert abs(run['heading_error'][-1]) < 1e-3
