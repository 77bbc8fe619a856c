"""
Kinematic car-like robot (the paper's Fig. 2A, after Kang et al. 1999), ROS-free.

State ``(x, y, yaw, phi)``: position of the base point (rear axle) [m], heading [rad] and steering
angle [rad]. Inputs: ``u1`` the linear velocity [m/s] and ``u2`` the steering rate [rad/s]::

    x'   = u1 cos(yaw)
    y'   = u1 sin(yaw)
    yaw' = u1 tan(phi) / l
    phi' = u2

The frame is REP 103: ``yaw`` is measured from +x, counter-clockwise. The paper's eqn (2) writes
``x' = v sin(theta), y' = v cos(theta)``, i.e. its ``theta`` is measured from +y towards +x
(clockwise): ``theta_paper = pi/2 - yaw``, and its curvature ``K`` has the opposite sign of ours
(``K = -tan(phi)/l``). Eqns (9)-(13) of the controller, taken from Kang et al., are written in the
REP 103 convention (see ``docs/tracking.md``), so only the planner's heading bins need mapping.

Limits: ``|u1| <= v_max``, ``|u2| <= phi_rate_max`` and ``|phi| <= phi_max`` (so the curvature
obeys ``|K| <= K_max = tan(phi_max) / l``). :func:`step` integrates exactly: the steering angle is
piecewise linear (a ramp, then held at the limit), the heading follows in closed form, the position
is an exact arc where ``phi`` is constant and a Gauss-Legendre quadrature of the exact heading
where it ramps.
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

K_MAX_DEFAULT = (2.0 * math.pi / 24.0) / 1.0  # [1/m] one 15 deg heading bin per 1 m cell
#: The car turns this many times tighter than the planner's lattice (docs/planner.md, decision
#: 'car steering margin'): lattice end points are rounded to cell centres, so the corners of a
#: planned path are sharper than the lattice's arcs; with the lattice's own K_max the car cannot
#: follow them and the closed loop stalls at cusps near the goal.
CURVATURE_MARGIN = 2.6

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
_MAX_PANEL_TURN = 0.2  # [rad] heading change per quadrature panel while the steering ramps


@dataclass
class CarParams:
    """
    Geometry and limits of the car-like robot.

    ``phi_max`` defaults to ``atan(wheelbase * CURVATURE_MARGIN * K_MAX_DEFAULT)`` (0.60 rad for
    l = 1 m): ``CURVATURE_MARGIN`` times the planner lattice's curvature of one 15 degree heading
    bin per 1 m cell. Pass a value to override (``atan(wheelbase * K_MAX_DEFAULT)`` is the
    lattice's own limit).
    """

    wheelbase: float = 1.0  # [m] l
    v_max: float = 1.0  # [m/s]
    phi_max: Optional[float] = None  # [rad] None -> atan(l * CURVATURE_MARGIN * K_MAX_DEFAULT)
    phi_rate_max: float = 2.0  # [rad/s]

    def __post_init__(self):
        if not (self.wheelbase > 0.0 and math.isfinite(self.wheelbase)):
            raise ValueError(f'wheelbase must be positive and finite, got {self.wheelbase}')
        if not (self.v_max > 0.0 and math.isfinite(self.v_max)):
            raise ValueError(f'v_max must be positive and finite, got {self.v_max}')
        if self.phi_max is None:
            self.phi_max = math.atan(self.wheelbase * CURVATURE_MARGIN * K_MAX_DEFAULT)
        if not 0.0 < self.phi_max < 0.5 * math.pi:
            raise ValueError(f'phi_max must lie in (0, pi/2) rad, got {self.phi_max}')
        if not self.phi_rate_max > 0.0:
            raise ValueError(f'phi_rate_max must be positive, got {self.phi_rate_max}')

    @property
    def k_max(self) -> float:
        """Largest curvature ``tan(phi_max) / l`` [1/m]."""
        return math.tan(self.phi_max) / self.wheelbase

    @property
    def min_turn_radius(self) -> float:
        """Smallest turning radius ``1 / K_max`` [m]."""
        return 1.0 / self.k_max


@dataclass
class CarState:
    """Pose and steering angle of the robot (REP 103: yaw from +x, counter-clockwise)."""

    x: float  # [m]
    y: float  # [m]
    yaw: float  # [rad]
    phi: float = 0.0  # [rad] steering angle


def wrap_angle(angle: float) -> float:
    """Wrap an angle to ``[-pi, pi)`` [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def clamp_inputs(u1: float, u2: float, params: CarParams) -> tuple:
    """
    Clamp ``(u1, u2)`` to ``|u1| <= v_max`` and ``|u2| <= phi_rate_max``.

    :returns: ``(u1, u2)`` as applied [m/s], [rad/s]. The steering-angle limit is enforced by
        :func:`step` (the ramp stops at ``+-phi_max``).
    """
    if not (math.isfinite(u1) and math.isfinite(u2)):
        raise ValueError(f'inputs must be finite, got u1={u1}, u2={u2}')
    u1 = min(max(u1, -params.v_max), params.v_max)
    u2 = min(max(u2, -params.phi_rate_max), params.phi_rate_max)
    return u1, u2


def yaw_rate(state: CarState, u1: float, params: CarParams) -> float:
    """
    Yaw rate ``u1 tan(phi) / l`` [rad/s] (what goes into ``Twist.angular.z``).

    ``u1`` is clamped to ``v_max`` and ``phi`` to ``phi_max`` as in :func:`step`.
    """
    u1 = min(max(u1, -params.v_max), params.v_max)
    phi = min(max(state.phi, -params.phi_max), params.phi_max)
    return u1 * math.tan(phi) / params.wheelbase


def _arc(x: float, y: float, yaw: float, u1: float, kappa: float, duration: float) -> tuple:
    """Exact motion at constant curvature ``kappa`` [1/m] for ``duration`` [s]."""
    dist = u1 * duration  # [m] signed
    turn = kappa * dist  # [rad]
    chord = dist * float(np.sinc(turn / (2.0 * math.pi)))  # [m] dist * sin(turn/2) / (turn/2)
    mid = yaw + 0.5 * turn
    return x + chord * math.cos(mid), y + chord * math.sin(mid), yaw + turn


def _ramp(x: float, y: float, yaw: float, phi: float, u1: float, u2: float, duration: float,
          wheelbase: float) -> tuple:
    """Motion while the steering angle ramps linearly at ``u2`` [rad/s] for ``duration`` [s]."""
    phi_end = phi + u2 * duration
    tan0 = math.tan(phi)

    def heading(tau):
        # yaw(tau) = yaw + (u1 / l) * integral_0^tau tan(phi + u2 t) dt
        #          = yaw - u1 / (l u2) * log(cos(phi + d) / cos(phi)),  d = u2 tau,
        # with cos(phi + d) / cos(phi) = 1 - 2 sin(d/2)^2 - tan(phi) sin(d): no cancellation
        # for small u2 (log1p(z) / u2 -> -tan(phi) tau)
        d = u2 * tau
        ratio_m1 = -2.0 * np.sin(0.5 * d) ** 2 - tan0 * np.sin(d)
        return yaw - (u1 / wheelbase) * np.log1p(ratio_m1) / u2

    turn = float(heading(duration)) - yaw
    panels = max(1, int(math.ceil(abs(turn) / _MAX_PANEL_TURN)))
    edges = np.linspace(0.0, duration, panels + 1)
    half = 0.5 * (edges[1:] - edges[:-1])
    centre = 0.5 * (edges[1:] + edges[:-1])
    tau = (centre[:, None] + half[:, None] * _GL_NODES[None, :]).ravel()
    weight = (half[:, None] * _GL_WEIGHTS[None, :]).ravel()
    theta = heading(tau)
    x += u1 * float(np.sum(weight * np.cos(theta)))
    y += u1 * float(np.sum(weight * np.sin(theta)))
    return x, y, yaw + turn, phi_end


def step(state: CarState, u1: float, u2: float, dt: float, params: CarParams) -> CarState:
    """
    Advance the robot by ``dt`` [s] under inputs held constant (zero-order hold).

    The inputs are clamped to the limits (:func:`clamp_inputs`), the steering angle stops at
    ``+-phi_max``. Exact up to the quadrature of the ramp phase (about 1e-15 m per step at the
    default limits); exact arcs where the steering angle is constant.

    :param state: present state (a ``phi`` beyond the limit is first clamped to it).
    :param u1: linear velocity [m/s].
    :param u2: steering rate [rad/s].
    :param dt: step [s], non-negative.
    :returns: the new state, ``yaw`` wrapped to ``[-pi, pi)``.
    """
    if not (dt >= 0.0 and math.isfinite(dt)):
        raise ValueError(f'dt must be non-negative and finite, got {dt}')
    u1, u2 = clamp_inputs(u1, u2, params)
    phi = min(max(state.phi, -params.phi_max), params.phi_max)
    x, y, yaw = state.x, state.y, state.yaw
    ramp = 0.0  # [s] time during which phi moves
    if u2 > 0.0:
        ramp = min(dt, (params.phi_max - phi) / u2)
    elif u2 < 0.0:
        ramp = min(dt, (-params.phi_max - phi) / u2)
    if ramp > 0.0:
        x, y, yaw, phi = _ramp(x, y, yaw, phi, u1, u2, ramp, params.wheelbase)
        phi = min(max(phi, -params.phi_max), params.phi_max)
    hold = dt - ramp
    if hold > 0.0:
        x, y, yaw = _arc(x, y, yaw, u1, math.tan(phi) / params.wheelbase, hold)
    return CarState(x=x, y=y, yaw=wrap_angle(yaw), phi=phi)


# ------------------------------------------------------------------ Twist <-> (u1, phi, u2)
#: [m/s] below this |linear.x| the steering angle of a Twist is undefined (it is held).
TWIST_STILL = 1e-3


def steer(phi: float, u2: float, dt: float, params: CarParams) -> float:
    """Return the steering angle ``phi + u2 dt`` [rad], within ``+-phi_max`` (controller side)."""
    return min(max(phi + u2 * dt, -params.phi_max), params.phi_max)


def twist_from_steering(u1: float, phi: float, params: CarParams) -> tuple:
    """
    Return the Twist ``(linear.x, angular.z)`` [m/s, rad/s] that commands ``u1`` at ``phi``.

    ``angular.z = u1 tan(phi) / l`` (:func:`yaw_rate`). A car base recovers ``phi`` with
    :func:`steering_from_twist`.
    """
    return float(u1), float(yaw_rate(CarState(0.0, 0.0, 0.0, phi), u1, params))


def steering_from_twist(linear_x: float, angular_z: float, phi_held: float,
                        params: CarParams) -> float:
    """
    Return the commanded steering angle ``atan(l angular.z / linear.x)`` [rad] of a Twist.

    While ``|linear.x| < TWIST_STILL`` the angle is undefined and ``phi_held`` is returned.
    """
    if abs(linear_x) < TWIST_STILL:
        return phi_held
    return math.atan(params.wheelbase * angular_z / linear_x)


def steering_rate_towards(phi_command: float, phi: float, dt: float,
                          params: CarParams) -> float:
    """Return ``u2 = clamp((phi_command - phi) / dt, +-phi_rate_max)`` [rad/s] (base side)."""
    limit = params.phi_rate_max
    return min(max((phi_command - phi) / dt, -limit), limit)
