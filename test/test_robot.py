"""The car-like robot model: exact integration against closed forms, and its limits."""

import math

from neurodyn_nav.core.robot import CarParams, CarState, CURVATURE_MARGIN, K_MAX_DEFAULT, step, \
    wrap_angle, yaw_rate
import numpy as np
import pytest


def _rk4(state, u1, u2, duration, params, n):
    """Fine RK4 reference of the unclamped model (u2 must not reach the steering limit)."""
    z = np.array([state.x, state.y, state.yaw, state.phi], dtype=float)

    def f(z):
        return np.array([u1 * math.cos(z[2]), u1 * math.sin(z[2]),
                         u1 * math.tan(z[3]) / params.wheelbase, u2])

    h = duration / n
    for _ in range(n):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


def test_default_steering_limit_is_a_margin_over_the_lattice():
    car = CarParams()
    assert car.phi_max == pytest.approx(math.atan(CURVATURE_MARGIN * 2.0 * math.pi / 24.0))
    assert car.k_max == pytest.approx(CURVATURE_MARGIN * K_MAX_DEFAULT)
    assert car.min_turn_radius == pytest.approx(24.0 / (2.0 * math.pi) / CURVATURE_MARGIN)
    long_car = CarParams(wheelbase=2.0)
    assert long_car.phi_max == pytest.approx(math.atan(2.0 * CURVATURE_MARGIN * K_MAX_DEFAULT))
    assert long_car.k_max == pytest.approx(CURVATURE_MARGIN * K_MAX_DEFAULT)
    assert CarParams(phi_max=0.5).phi_max == 0.5


@pytest.mark.parametrize('kwargs', [{'wheelbase': 0.0}, {'v_max': -1.0}, {'phi_max': 1.6},
                                    {'phi_max': 0.0}, {'phi_rate_max': 0.0}])
def test_invalid_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        CarParams(**kwargs)


def test_straight_line_is_exact():
    car = CarParams()
    state = CarState(1.0, 2.0, 0.3)
    for _ in range(10):
        state = step(state, 0.7, 0.0, 0.1, car)
    assert state.x == pytest.approx(1.0 + 0.7 * math.cos(0.3), abs=1e-14)
    assert state.y == pytest.approx(2.0 + 0.7 * math.sin(0.3), abs=1e-14)
    assert state.yaw == pytest.approx(0.3, abs=1e-15)


@pytest.mark.parametrize('u1', [1.0, -0.6])
def test_constant_steering_gives_the_closed_form_arc(u1):
    car = CarParams(wheelbase=1.5)
    phi = 0.2
    radius = car.wheelbase / math.tan(phi)  # [m]
    x0, y0, yaw0 = 3.0, -1.0, 0.4
    state = CarState(x0, y0, yaw0, phi)
    dt = 0.05
    n = 400
    for _ in range(n):
        state = step(state, u1, 0.0, dt, car)
    turn = u1 * n * dt / radius
    # closed form: centre of the circle on the left of the heading
    cx, cy = x0 - radius * math.sin(yaw0), y0 + radius * math.cos(yaw0)
    x = cx + radius * math.sin(yaw0 + turn)
    y = cy - radius * math.cos(yaw0 + turn)
    assert state.x == pytest.approx(x, abs=1e-11)
    assert state.y == pytest.approx(y, abs=1e-11)
    assert wrap_angle(state.yaw - (yaw0 + turn)) == pytest.approx(0.0, abs=1e-12)
    assert state.phi == phi


def test_steering_ramp_matches_a_fine_rk4():
    car = CarParams(phi_max=1.0, phi_rate_max=2.0)
    start = CarState(0.5, 0.5, -0.2, -0.3)
    got = step(start, 0.9, 0.8, 0.5, car)  # phi ramps -0.3 -> 0.1, one big step
    ref = _rk4(start, 0.9, 0.8, 0.5, car, 2000)
    assert [got.x, got.y, got.yaw, got.phi] == pytest.approx(list(ref), abs=1e-10)


def test_tiny_steering_rate_is_not_lost_to_cancellation():
    # regression: log(cos(phi0) / cos(phi0 + u2 t)) / u2 cancels for tiny u2
    car = CarParams()
    start = CarState(0.0, 0.0, 0.0, 0.25)
    got = step(start, 1.0, 1e-14, 0.1, car)
    ref = step(start, 1.0, 0.0, 0.1, car)
    assert got.yaw == pytest.approx(ref.yaw, rel=1e-9)
    assert got.yaw == pytest.approx(0.1 * math.tan(0.25), rel=1e-9)


def test_one_step_equals_many_steps_through_the_limit():
    car = CarParams()
    start = CarState(0.0, 0.0, 0.0, 0.0)
    one = step(start, 1.0, 1.0, 1.0, car)  # reaches phi_max after 0.256 s, then holds
    many = start
    for _ in range(100):
        many = step(many, 1.0, 1.0, 0.01, car)
    assert one.phi == car.phi_max == many.phi
    assert [one.x, one.y, one.yaw] == pytest.approx([many.x, many.y, many.yaw], abs=1e-12)


def test_limits_are_enforced():
    car = CarParams(v_max=1.0, phi_rate_max=0.5)
    start = CarState(0.0, 0.0, 0.0, 0.0)
    fast = step(start, 5.0, 0.0, 1.0, car)
    assert fast.x == pytest.approx(1.0)  # |u1| <= v_max
    back = step(start, -5.0, 0.0, 1.0, car)
    assert back.x == pytest.approx(-1.0)
    slow = step(start, 0.0, 10.0, 0.2, car)
    assert slow.phi == pytest.approx(0.1)  # |u2| <= phi_rate_max
    held = start
    for _ in range(50):
        held = step(held, 1.0, 0.5, 0.1, car)
        assert abs(held.phi) <= car.phi_max
    assert held.phi == car.phi_max
    over = step(CarState(0.0, 0.0, 0.0, 1.2), 1.0, 0.0, 0.1, car)
    assert over.phi == car.phi_max  # a state beyond the limit is clamped
    assert over.yaw == pytest.approx(0.1 * car.k_max)  # |K| <= K_max


def test_yaw_rate_is_what_goes_on_the_wire():
    car = CarParams()
    state = CarState(0.0, 0.0, 0.0, 0.1)
    assert yaw_rate(state, 0.8, car) == pytest.approx(0.8 * math.tan(0.1) / car.wheelbase)
    assert yaw_rate(state, 3.0, car) == pytest.approx(math.tan(0.1))  # u1 clamped to v_max
    assert yaw_rate(CarState(0.0, 0.0, 0.0, -1.0), 1.0, car) == pytest.approx(-car.k_max)
    # the model turns at exactly that rate while phi is held
    after = step(state, 0.8, 0.0, 0.01, car)
    assert after.yaw / 0.01 == pytest.approx(yaw_rate(state, 0.8, car))


def test_bad_step_arguments_raise():
    car = CarParams()
    with pytest.raises(ValueError):
        step(CarState(0.0, 0.0, 0.0), 1.0, 0.0, -0.1, car)
    with pytest.raises(ValueError):
        step(CarState(0.0, 0.0, 0.0), float('nan'), 0.0, 0.1, car)
    assert step(CarState(1.0, 2.0, 3.0, 0.1), 1.0, 1.0, 0.0, car) == CarState(1.0, 2.0, 3.0, 0.1)


def _drive(conversion, *, control_dt, sim_dt, seconds=25.0):
    """Follow an S-shaped path with the neural controller; return the (x, y) trajectory."""
    from neurodyn_nav.core import robot
    from neurodyn_nav.core.tracking import TrackingController, TrackingParams
    car = CarParams()
    s = np.linspace(0.0, 20.0, 81)
    path = np.column_stack([s, 2.0 * np.sin(s / 3.0), np.arctan2(2.0 / 3.0 * np.cos(s / 3.0),
                                                                 1.0)])
    controller = TrackingController(TrackingParams(kind='neural'), car)
    controller.set_path(path)
    state = CarState(0.0, 0.3, 0.2, 0.0)
    phi_controller, phi_command, twist = 0.0, 0.0, (0.0, 0.0)
    out, t, next_control = [], 0.0, 0.0
    while t < seconds:
        if t >= next_control - 1e-12:
            next_control += control_dt
            command = controller.command(CarState(state.x, state.y, state.yaw,
                                                  phi_controller if conversion else state.phi),
                                         control_dt)
            if conversion:  # the controller node's side: phi state, Twist
                phi_controller = robot.steer(phi_controller, command.u2, control_dt, car)
                twist = robot.twist_from_steering(command.u1, phi_controller, car)
            else:
                u1, u2 = command.u1, command.u2
        if conversion:  # the simulator node's side: Twist -> phi command -> steering rate
            phi_command = robot.steering_from_twist(*twist, phi_command, car)
            u1, u2 = twist[0], robot.steering_rate_towards(phi_command, state.phi, sim_dt, car)
        state = step(state, u1, u2, sim_dt, car)
        t += sim_dt
        out.append((state.x, state.y))
    return np.asarray(out)


def test_twist_conversion_gives_the_headless_trajectory():
    """
    The nodes' Twist <-> (u1, phi, u2) conversion drives the car as the headless loop does.

    At one rate (controller = simulator = 100 Hz) the trajectories agree within 1e-6 m; at the
    nodes' rates (controller 50 Hz, simulator 100 Hz) within 0.01 m over 25 m of an S-curve
    (the headless loop at 50 Hz is the reference: the simulator reaches each new steering
    angle in one of its own steps instead of ramping over the controller's period).
    """
    same = np.abs(_drive(True, control_dt=0.01, sim_dt=0.01)
                  - _drive(False, control_dt=0.01, sim_dt=0.01)).max()
    nodes = np.abs(_drive(True, control_dt=0.02, sim_dt=0.01)
                   - _drive(False, control_dt=0.02, sim_dt=0.01)).max()
    print(f'conversion vs headless: {same:.2e} m at one rate, {nodes:.4f} m at the nodes rates')
    assert same < 1e-6
    assert nodes < 0.01


def test_steering_from_twist_holds_when_still():
    from neurodyn_nav.core import robot
    car = CarParams()
    assert robot.steering_from_twist(0.0, 0.3, 0.2, car) == 0.2
    v, w = robot.twist_from_steering(0.5, 0.3, car)
    assert robot.steering_from_twist(v, w, 0.0, car) == pytest.approx(0.3)
    assert robot.steer(0.5, 10.0, 0.1, car) == car.phi_max
    assert robot.steering_rate_towards(1.0, 0.0, 0.01, car) == car.phi_rate_max
