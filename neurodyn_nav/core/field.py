"""
The neural field: additive neural dynamics over (x, y, heading), eqns (6) and (7).

``dxi/dt = -A xi + sum_j w_ij [xj]^+ + I_i`` with ``I_i = +E`` at the target, ``-E`` at obstacle
neurons and 0 elsewhere; ``w_ij`` from :mod:`neurodyn_nav.core.lattice`.

Integration (documented in docs/planner.md): exponential Euler, exact for the decay term with the
lateral and external input held over the step,

    x(t + dt) = a x(t) + (1 - a)/A * (sum_j w_ij [xj(t)]^+ + I_i),   a = exp(-A dt),

which is stable for every ``dt > 0`` (a convex combination of the old value and the local
equilibrium, whose map is a contraction because ``sum_j w_ij < A`` for the paper's numbers). The
default ``dt = 1`` (ten decay time constants) makes one update one hop of propagation, the fastest
any local update can propagate activity.

Representation: with the paper's parameters activity falls about tenfold per hop, so plain float64
underflows about 300 hops from the target. By default (``log_domain=True``) each neuron stores an
extended-exponent number ``x = m * 2**e`` (float64 mantissa, int32 exponent) and the update is
computed as the plain form computes it, every term scaled by a power of two first
(:mod:`neurodyn_nav.core.kernel`: a numba kernel, or its numpy twin with identical results). The
same dynamics, in a representation that cannot underflow (decision 19). ``kernel='logsumexp'``
is the former log-domain form (sign and ``ln|x|``, a log-sum-exp per neuron), kept as a
reference; ``log_domain=False`` is the paper's plain form.
"""

from dataclasses import dataclass, fields
import math
import time

from neurodyn_nav.core import kernel as ext_kernel
from neurodyn_nav.core.lattice import build_lattice, distinct_offsets, motion_masks
from neurodyn_nav.core.lattice import segment_cells
from neurodyn_nav.core.world import changed_box
import numpy as np


#: Values of ``FieldParams.kernel``: the extended-exponent kernels and the log-sum-exp reference.
KERNELS = ('auto', 'numba', 'numpy', 'logsumexp')
#: Values of ``FieldParams.cold_start``: Gauss-Seidel sweeps, or the paper's synchronous updates.
COLD_STARTS = ('sweep', 'synchronous')
#: The sweeps' orders (rows, columns): +1 ascending, -1 descending; a cold start cycles them.
SWEEP_ORDERS = ((1, 1), (1, -1), (-1, -1), (-1, 1))


def prepare_kernel(params) -> None:
    """
    Start loading (or compiling) the numba kernels ``params`` (FieldParams) will run, if any.

    In a background thread: the numpy twin runs meanwhile (decision 19). A planner calls it as it
    is created, so that the kernel is ready by its first map; the other processes that import
    this module (every node reads its defaults) do not pay for numba.
    """
    if params.kernel in ('auto', 'numba') and params.log_domain and \
            ext_kernel.numba_available():
        ext_kernel.start_compile()
        if params.kernel_threads != 1 or params.spread_threads != 1:
            ext_kernel.start_parallel_compile()  # the serial kernel runs meanwhile


class GoalError(ValueError):
    """A target that cannot be used (off the map, inside an obstacle, malformed)."""

    OFF_MAP = 'off the map'
    IN_OBSTACLE = 'inside an obstacle'

    def __init__(self, message: str, *, kind: str = '') -> None:
        """Keep ``kind`` (OFF_MAP, IN_OBSTACLE or '') beside the message."""
        super().__init__(message)
        self.kind = kind


@dataclass
class FieldParams:
    """Parameters of the neural field; defaults are the paper's (section 4.1)."""

    n_theta: int = 24           # heading bins
    A: float = 10.0             # passive decay rate [1/time]
    mu: float = 1.0             # lateral weight scale, w = mu/d
    r0: float = 2.0             # connection radius [state-space units]
    E: float = 100.0            # external input magnitude
    dt: float = 1.0             # model time per update [time]
    step_cells: float = 1.0     # arc length of one motion [cells]
    heading_scale: float = 1.0  # length of one heading bin in state space [cells]
    log_domain: bool = True     # False: the paper's plain float64 form (underflows ~300 hops out)
    settle_tol: float = 1e-6    # largest change of ln(activity) for "settled"
    skip_tol: float = 1e-12     # a change of ln(activity) below this does not wake neighbours
    corner_safe: bool = True    # False: the paper's lattice (no check between lattice points)
    reverse_penalty: float = 20.0  # backward weights w/penalty, ascent rho = 1/penalty (1: paper)
    kernel: str = 'auto'        # log domain: auto | numba | numpy | logsumexp (decision 19)
    kernel_threads: int = 1     # numba kernel: 1 one thread, 0 numba's threads on big updates
    spread_threads: int = 0     # the same while the activity spreads to the waiting robot
    cold_start: str = 'sweep'   # sweep | synchronous (the paper): the cold start (decision 23)

    _RANGES = {
        'n_theta': (4, 360), 'A': (1e-6, 1e6), 'mu': (1e-9, 1e6), 'r0': (1e-6, 100.0),
        'E': (1e-9, 1e12), 'dt': (1e-9, 1e9), 'step_cells': (0.5, 10.0),
        'heading_scale': (1e-3, 1e3), 'settle_tol': (0.0, 1.0),
        'skip_tol': (0.0, 1e-3), 'reverse_penalty': (1.0, 1e6), 'kernel_threads': (0, 1),
        'spread_threads': (0, 1),
    }

    def validate(self):
        """Raise ValueError naming the first parameter out of its range."""
        for name, (low, high) in self._RANGES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'planner parameter {name} must be a number, got {value!r}')
            if not (math.isfinite(value) and low <= value <= high):
                raise ValueError(f'planner parameter {name}={value!r} is out of range '
                                 f'[{low}, {high}]')
        if self.kernel not in KERNELS:
            raise ValueError(f'planner parameter kernel must be one of {KERNELS}, got '
                             f'{self.kernel!r}')
        if self.cold_start not in COLD_STARTS:
            raise ValueError(f'planner parameter cold_start must be one of {COLD_STARTS}, got '
                             f'{self.cold_start!r}')
        if self.kernel == 'numba' and not ext_kernel.numba_available():
            raise ValueError("planner parameter kernel='numba' needs numba (pip install numba); "
                             "'auto' runs the numpy kernel without it")
        for name in ('n_theta', 'kernel_threads', 'spread_threads'):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f'planner parameter {name} must be an integer, got '
                                 f'{getattr(self, name)}')
        for name in ('log_domain', 'corner_safe'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'planner parameter {name} must be true or false, got '
                                 f'{getattr(self, name)!r}')
        return self

    @classmethod
    def from_dict(cls, values, *, source='parameters'):
        """Build from a mapping, rejecting unknown names; ``source`` names it in errors."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'{source}: unknown planner parameter(s) {unknown}; '
                             f'known: {sorted(known)}')
        return cls(**dict(values)).validate()


class NeuralField:
    """
    The activity landscape over a grid, its inputs, its dynamics and its ascent.

    A neuron is addressed as ``(k, iy, ix)``; arrays are ``[k, iy, ix]``.
    """

    def __init__(self, geometry, params=None, *, obstacles=None):
        """Create a field with zero activity over ``geometry`` (a GridGeometry)."""
        self.params = (params or FieldParams()).validate()
        p = self.params
        self.geometry = geometry
        self.lattice = build_lattice(int(p.n_theta), step_cells=p.step_cells, mu=p.mu, r0=p.r0,
                                     heading_scale=p.heading_scale,
                                     reverse_penalty=p.reverse_penalty)
        # ln(rho_ij) of the ascent per (k, slot): 0 forward, -ln(reverse_penalty) backward
        self._log_preference = np.log(self.lattice.preference).tolist()
        self.n_theta = self.lattice.n_theta
        self.shape = (self.n_theta, geometry.ny, geometry.nx)
        self._pad = self.lattice.pad
        self._decay = math.exp(-p.A * p.dt)
        self._gain = (1.0 - self._decay) / p.A
        padded = (self.n_theta, geometry.ny + 2 * self._pad, geometry.nx + 2 * self._pad)
        # representation: 'ext' (m * 2**e), 'logsumexp' (sign and ln|x|) or 'plain' (x)
        self._repr = ('plain' if not p.log_domain else
                      'logsumexp' if p.kernel == 'logsumexp' else 'ext')
        self._exponent = self._positive = self._negative = None
        if self._repr == 'logsumexp':
            self._state = np.full(padded, -np.inf)  # ln|x|
            self._positive = np.full(padded, -np.inf)  # ln(x) where x > 0, else -inf
            self._negative = np.zeros(self.shape, dtype=bool)  # sign of x (True: x < 0)
        elif self._repr == 'ext':
            self._state = np.zeros(padded)  # mantissa m, 1 <= |m| < 2**64, or 0
            self._exponent = np.full(padded, ext_kernel.ZERO_EXP, dtype=np.int32)  # e, 64 k
            prepare_kernel(p)
        else:
            self._state = np.zeros(padded)  # x
        self._dirty = None  # [y0, y1, x0, x1] cells whose neighbourhood changed (log domain)
        self._threads = int(p.kernel_threads)  # of the present update (update(threads=...))
        self._obstacles = np.zeros((geometry.ny, geometry.nx), dtype=bool)
        self._target = None          # tuple of index arrays (k, iy, ix), or None
        self._target_cell = None     # (ix, iy)
        self._target_heading = None  # k or None (any heading)
        self._fed = False  # a target (or set_log_activity) has given activity that outlives it
        self.iterations = 0
        self.update_seconds = 0.0
        self.last_delta = math.inf
        self.last_new_positive = 0
        self._offsets, self._offset_index = distinct_offsets(self.lattice)
        self._segments = [segment_cells(dx, dy) for dx, dy in self._offsets]
        # _lookup[k]: (slot, dx, dy, k_next, weight, offset index) of the connected motions
        self._lookup = [[m + (int(self._offset_index[k, m[0]]),) for m in self.lattice.motions(k)]
                        for k in range(self.n_theta)]
        # _free[i, iy, ix]: the motion with offset _offsets[i] from (ix, iy) is a connection
        # (corner rule, decision 9); None with corner_safe false (every motion on the map is)
        self._free = (motion_masks(self._obstacles, self._offsets) if p.corner_safe else None)
        # the numba kernel's padded copies (False / no obstacle in the padding); _free is a view
        # of _free_padded, so that motion_masks(out=_free) keeps both (corner_safe false: every
        # motion from a cell on the map)
        self._free_padded = np.zeros((len(self._offsets),) + padded[1:], dtype=bool)
        inner = (slice(None), slice(self._pad, self._pad + geometry.ny),
                 slice(self._pad, self._pad + geometry.nx))
        if self._free is not None:
            self._free_padded[inner] = self._free
            self._free = self._free_padded[inner]
        else:
            self._free_padded[inner] = True
        self._obstacles_padded = np.zeros(padded[1:], dtype=bool)
        self._reach = np.zeros(padded, dtype=bool)  # support of the present target's activity
        self._reach_next = None  # the compiled growth's scratch buffer
        self._reach_joined = np.zeros(4, dtype=np.int64)  # its box of the neurons that joined
        self._reach_growing = False
        self._reach_box = None  # [y0, y1, x0, x1] cells that joined the reach in its last growth
        self._sweeps = 0  # sweeps of the present cold start (decision 23)
        self._swept_from_zero = False  # they started from zero, no obstacle change since
        self._sweep_phase = 0  # its first order in SWEEP_ORDERS
        self._quiet_sweeps = 0  # the last sweeps in a row that made no neuron positive
        if obstacles is not None:
            self.set_obstacles(obstacles)

    # ----------------------------------------------------------------------------- inputs
    def set_obstacles(self, mask):
        """
        Set the obstacle cells (bool ``[iy, ix]``): every heading of them gets ``-E``.

        Return True when the cells changed.
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self._obstacles.shape:
            raise ValueError(f'obstacle mask has shape {mask.shape}, expected '
                             f'{self._obstacles.shape}')
        if self._target_cell is not None and mask[self._target_cell[1], self._target_cell[0]]:
            raise GoalError('the new obstacles cover the target cell '
                            f'{self._target_cell}: keep the target out of obstacles')
        box = changed_box(mask, self._obstacles)  # (y0, y1, x0, x1) of the change, or None
        if box is not None:
            self._mark_dirty(*box)
        changed = box is not None
        self._obstacles = mask.copy()
        g = self.geometry
        self._obstacles_padded[self._pad:self._pad + g.ny, self._pad:self._pad + g.nx] = mask
        if changed:
            if self._free is not None:
                pad = self._pad
                motion_masks(mask, self._offsets, out=self._free,
                             region=(box[0] - pad, box[1] + pad, box[2] - pad, box[3] + pad))
            self._reset_reach()
            self._swept_from_zero = False
        return changed

    @property
    def obstacles(self):
        """Return the obstacle cells (bool ``[iy, ix]``, read-only view)."""
        view = self._obstacles.view()
        view.flags.writeable = False
        return view

    def neuron_of(self, x, y, yaw=None):
        """
        Return the neuron ``(k, iy, ix)`` nearest to pose (x, y, yaw) [m, rad], or None.

        ``yaw=None`` gives heading bin 0.
        """
        cell = self.geometry.cell_of(x, y)
        if cell is None:
            return None
        k = 0 if yaw is None else self.heading_bin(yaw)
        return k, cell[1], cell[0]

    def heading_bin(self, yaw):
        """Return the heading bin nearest to ``yaw`` [rad] (REP 103)."""
        if not math.isfinite(yaw):
            raise ValueError(f'yaw must be finite, got {yaw!r}')
        return int(round(yaw / (2.0 * math.pi / self.n_theta))) % self.n_theta

    def pose_of(self, neuron):
        """Return the configuration (x, y, yaw) [m, rad] of neuron ``(k, iy, ix)``."""
        k, iy, ix = neuron
        x, y = self.geometry.center(ix, iy)
        yaw = math.remainder(2.0 * math.pi * k / self.n_theta, 2.0 * math.pi)
        return x, y, yaw

    def set_target(self, x, y, yaw=None):
        """
        Put ``+E`` on the target: one neuron when ``yaw`` is given, all headings otherwise.

        Raises GoalError (and keeps the old target) when the goal is malformed, off the map or in
        an obstacle cell.
        """
        for name, value in (('x', x), ('y', y)) + ((('yaw', yaw),) if yaw is not None else ()):
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise GoalError(f'goal {name} must be a finite number, got {value!r}')
        cell = self.geometry.cell_of(x, y)
        if cell is None:
            g = self.geometry
            raise GoalError(f'goal ({x:.3f}, {y:.3f}) is off the map (x in [{g.origin_x}, '
                            f'{g.origin_x + g.nx * g.resolution}], y in [{g.origin_y}, '
                            f'{g.origin_y + g.ny * g.resolution}])', kind=GoalError.OFF_MAP)
        ix, iy = cell
        if self._obstacles[iy, ix]:
            raise GoalError(f'goal ({x:.3f}, {y:.3f}) is inside an obstacle (cell {ix}, {iy})',
                            kind=GoalError.IN_OBSTACLE)
        if yaw is None:
            ks = np.arange(self.n_theta)
            self._target_heading = None
        else:
            self._target_heading = self.heading_bin(yaw)
            ks = np.array([self._target_heading])
        self._mark_target_dirty()
        self._target = (ks, np.full(ks.shape, iy), np.full(ks.shape, ix))
        self._target_cell = (ix, iy)
        self._fed = True
        self._mark_target_dirty()
        self._reset_reach()
        self._swept_from_zero = False  # a new input: begin_sweeps starts from zero again

    def _mark_target_dirty(self):
        if self._target_cell is not None:
            ix, iy = self._target_cell
            self._mark_dirty(iy, iy + 1, ix, ix + 1)

    def clear_target(self):
        """Remove the target input (the landscape then decays)."""
        self._mark_target_dirty()
        self._target = None
        self._target_cell = None
        self._target_heading = None
        self._reset_reach()
        self._swept_from_zero = False

    @property
    def target_cell(self):
        """Return the target cell ``(ix, iy)`` or None."""
        return self._target_cell

    def at_target(self, neuron):
        """Return True when ``neuron`` is a target neuron."""
        if self._target_cell is None:
            return False
        k, iy, ix = neuron
        if (ix, iy) != self._target_cell:
            return False
        return self._target_heading is None or k == self._target_heading

    # ----------------------------------------------------------------------------- dynamics
    def _interior(self, plane=None):
        p = self._pad
        ny, nx = self.geometry.ny, self.geometry.nx
        if plane is None:
            return self._state[:, p:p + ny, p:p + nx]
        return self._state[plane, p:p + ny, p:p + nx]

    def _shifted(self, source, k_next, dx, dy):
        p = self._pad
        ny, nx = self.geometry.ny, self.geometry.nx
        return source[k_next, p + dy:p + dy + ny, p + dx:p + dx + nx]

    def _lateral_linear(self, positive):
        out = np.zeros(self.shape)
        for k in range(self.n_theta):
            for _, dx, dy, k2, w, oi in self._lookup[k]:
                term = w * self._shifted(positive, k2, dx, dy)
                if self._free is not None:
                    term[~self._free[oi]] = 0.0
                out[k] += term
        return out

    def update(self, count=1, *, threads=None):
        """
        Advance the dynamics by ``count`` updates (each ``dt`` of model time).

        ``threads`` (0 or 1) overrides ``kernel_threads`` for these updates (the planner's
        spreading: ``spread_threads``); the result is the same in every bit.
        """
        self._threads = int(self.params.kernel_threads if threads is None else threads)
        start = time.perf_counter()
        for _ in range(int(count)):
            if self._repr == 'ext':
                self._update_ext()
            elif self._repr == 'logsumexp':
                self._update_log()
            else:
                self._update_linear()
            self._grow_reach()
            self.iterations += 1
        self.update_seconds += time.perf_counter() - start

    @property
    def can_sweep(self) -> bool:
        """Return True when :meth:`sweep` can run: the numba kernel of the ext form is loaded."""
        return (self._repr == 'ext' and self.params.kernel in ('auto', 'numba')
                and ext_kernel.numba_kernel() is not None)

    @property
    def size(self) -> int:
        """Return the number of neurons (cells x headings)."""
        return self.n_theta * self.geometry.nx * self.geometry.ny

    @property
    def swept_from_zero(self) -> bool:
        """Return True while the sweeps since :meth:`begin_sweeps` saw no change of the inputs."""
        return self._swept_from_zero

    @property
    def sweeps(self) -> int:
        """Return the sweeps since :meth:`begin_sweeps` (decision 23)."""
        return self._sweeps

    def begin_sweeps(self, *, toward=None) -> None:
        """
        Start a cold start by sweeps (decision 23): every neuron at zero, the reach restarted.

        The fixed point of eqn (6) does not depend on the activity it starts from, so the old
        landscape is dropped; the sweeps then build the present target's alone. ``toward`` (a
        neuron, the robot's): the first sweep runs from the target towards it.
        """
        self._sweep_phase = 0
        if toward is not None and self._target_cell is not None:
            ix, iy = self._target_cell
            order = (1 if toward[1] >= iy else -1, 1 if toward[2] >= ix else -1)
            self._sweep_phase = SWEEP_ORDERS.index(order)
        self._state[...] = 0.0
        if self._exponent is not None:
            self._exponent[...] = ext_kernel.ZERO_EXP
        self._sweeps = 0
        self._quiet_sweeps = 0
        self._swept_from_zero = True
        self._reset_reach()
        self.touch()

    def sweep(self, count: int = 1) -> None:
        """
        Run ``count`` Gauss-Seidel sweeps of eqn (6) over the whole grid (decision 23).

        Each sweep visits every neuron once, in place, in the next of :data:`SWEEP_ORDERS`, and
        converges to the same fixed point as :meth:`update`. The reach is the positive support
        (the sweeps start from zero: :meth:`begin_sweeps`); it grows until four sweeps in a row,
        one of each order, add no positive neuron. Counted as updates (``iterations``).
        """
        if not self.can_sweep:
            raise RuntimeError('sweeps need the numba kernel of the ext form (can_sweep)')
        compiled = ext_kernel.numba_kernel()
        spec = self._kernel_spec()
        result = np.zeros(3)
        start = time.perf_counter()
        p, g = self._pad, self.geometry
        for _ in range(int(count)):
            order = SWEEP_ORDERS[(self._sweep_phase + self._sweeps) % len(SWEEP_ORDERS)]
            compiled.sweep(self._state, self._exponent, p, order[0], order[1], spec['dx'],
                           spec['dy'], spec['k2'], spec['w'], spec['oi'], spec['nslots'],
                           self._free_padded, self._obstacles_padded, spec['target_k'],
                           spec['tx'], spec['ty'], spec['decay'], spec['gain'], spec['E'],
                           ext_kernel.exponent_block(spec['E']), result)
            self._sweeps = self._sweeps + 1
            rmax, rmin, new = float(result[0]), float(result[1]), int(result[2])
            self.last_delta = 0.0 if rmax <= 0.0 else max(
                math.log(rmax) if rmax < math.inf else math.inf,
                -math.log(rmin) if rmin > 0.0 else math.inf)
            self.last_new_positive = new
            self._quiet_sweeps = 0 if new else self._quiet_sweeps + 1
            self.iterations += 1
        if self._swept_from_zero:  # every positive neuron is the present target's
            self._reach[:, p:p + g.ny, p:p + g.nx] = \
                self._state[:, p:p + g.ny, p:p + g.nx] > 0.0
            self._reach_growing = self._target is not None and \
                self._quiet_sweeps < len(SWEEP_ORDERS)
            self._reach_box = [0, g.ny, 0, g.nx]
        else:  # a change since: activity it cut off may be left, so the reach grows by a hop
            self._grow_reach()
        self.touch()  # the next update recomputes every neuron
        self.update_seconds += time.perf_counter() - start

    # ----------------------------------------------------------------------------- reach
    def _reset_reach(self):
        """Restart the reach of the present target: its own neurons only (see _grow_reach)."""
        self._reach[...] = False
        if self._target is not None:
            p = self._pad
            tk, tiy, tix = self._target
            self._reach[tk, tiy + p, tix + p] = True
            ix, iy = self._target_cell
            self._reach_box = [iy, iy + 1, ix, ix + 1]
        self._reach_growing = self._target is not None

    def _grow_reach(self):
        """
        Grow the reach of the present target by one hop, as its positive activity spreads.

        ``reach`` is the support that the activity fed by the *present* target has: the target
        neurons, then every free neuron with a neighbour in the reach, one hop per update,
        exactly as eqn (6) spreads positive activity. It differs from the positive support of
        the activity itself only by what an old target or an old world left behind, which fades
        geometrically but, in the log domain, never reaches zero. When the reach stops growing
        and does not contain the robot, the target is unreachable (docs/planner.md, decision 7).
        """
        if not self._reach_growing:
            return
        p, g = self._pad, self.geometry
        compiled = (ext_kernel.numba_kernel() if self._repr == 'ext'
                    and self.params.kernel in ('auto', 'numba') else None)
        if compiled is not None:  # the same rule, compiled (tested against the numpy form)
            # only the neighbours of the neurons that joined last can join now
            y0, y1, x0, x1 = self._reach_box
            y0, y1 = max(0, y0 - p), min(g.ny, y1 + p)
            x0, x1 = max(0, x0 - p), min(g.nx, x1 + p)
            spec = self._kernel_spec()
            if self._reach_next is None:
                self._reach_next = np.zeros_like(self._reach)
            self._reach_growing = compiled.grow_reach(
                self._reach, self._reach_next, p, y0, y1, x0, x1, spec['dx'], spec['dy'],
                spec['k2'], spec['oi'], spec['nslots'], self._free_padded,
                self._obstacles_padded, self._reach_joined) > 0
            self._reach_box = self._reach_joined.tolist()
            return
        old = self._reach
        new = old.copy()
        for k in range(self.n_theta):
            plane = new[k, p:p + g.ny, p:p + g.nx]
            for _, dx, dy, k2, _, oi in self._lookup[k]:
                if self._free is None:
                    plane |= old[k2, p + dy:p + dy + g.ny, p + dx:p + dx + g.nx]
                else:
                    plane |= old[k2, p + dy:p + dy + g.ny, p + dx:p + dx + g.nx] & self._free[oi]
        new[:, p:p + g.ny, p:p + g.nx][:, self._obstacles] = False
        joined = (new != old).any(axis=0)[p:p + g.ny, p:p + g.nx]
        self._reach_growing = bool(joined.any())
        if self._reach_growing:
            rows, cols = np.flatnonzero(joined.any(axis=1)), np.flatnonzero(joined.any(axis=0))
            self._reach_box = [int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1]
        self._reach = new

    def in_reach(self, neuron):
        """Return True when the present target's activity has reached ``neuron``."""
        k, iy, ix = neuron
        return bool(self._reach[k, iy + self._pad, ix + self._pad])

    def unreachable_from(self, neuron):
        """
        Return True when the target cannot be reached from ``neuron``.

        The reach of the present target has stopped growing (the network has settled as far as
        this target's activity goes) and contains neither ``neuron`` nor a free neighbour of it.
        With no target at all, nothing is reachable.
        """
        if self._target is None:
            return True
        if self._reach_growing or self.in_reach(neuron):
            return False
        return not any(self.in_reach(n) for _, n in self.neighbours(neuron)
                       if not self._obstacles[n[1], n[2]])

    def _update_linear(self):
        E = self.params.E
        positive = np.maximum(self._state, 0.0)
        lateral = self._lateral_linear(positive)
        if self._target is not None:
            lateral[self._target] += E
        lateral[:, self._obstacles] -= E
        old = self._interior()
        new = self._decay * old + self._gain * lateral
        both = (old > 0) & (new > 0)
        with np.errstate(divide='ignore', invalid='ignore'):
            delta = np.abs(np.log(new[both]) - np.log(old[both]))
        self.last_delta = float(delta.max()) if delta.size else 0.0
        self.last_new_positive = int(np.count_nonzero((new > 0) & ~(old > 0)))
        old[...] = new

    def set_log_activity(self, log_x):
        """
        Set every neuron's activity to ``exp(log_x)`` (float ``[k, iy, ix]``; -inf: zero).

        For benchmarks and tests: a landscape far beyond float64's range can be given (the plain
        form underflows it to 0). Every neuron is marked for recomputation.
        """
        log_x = np.asarray(log_x, dtype=float)
        if log_x.shape != self.shape:
            raise ValueError(f'log activity has shape {log_x.shape}, expected {self.shape}')
        p, g = self._pad, self.geometry
        inner = (slice(None), slice(p, p + g.ny), slice(p, p + g.nx))
        if self._repr == 'ext':
            finite = np.isfinite(log_x)
            log2 = np.where(finite, log_x, 0.0) / math.log(2.0)
            block = 64 * np.floor(log2 / 64)
            mantissa = np.exp2(log2 - block)
            block = np.where(mantissa >= 2.0 ** 64, block + 64, block)  # rounding at the edge
            mantissa = np.exp2(log2 - block)
            self._state[inner] = np.where(finite, np.clip(mantissa, 1.0, 2.0 ** 64 * (1 - 1e-16)),
                                          0.0)
            self._exponent[inner] = np.where(finite, block, ext_kernel.ZERO_EXP)
        elif self._repr == 'logsumexp':
            self._state[inner] = log_x
            self._positive[inner] = log_x
            self._negative[...] = False
        else:
            self._state[inner] = np.exp(log_x)
        self._fed = True
        self.touch()

    def touch(self):
        """Mark every neuron for recomputation: the next update costs a full sweep."""
        self._mark_dirty(0, self.geometry.ny, 0, self.geometry.nx)

    def _mark_dirty(self, y0, y1, x0, x1):
        """Mark cells [y0:y1, x0:x1] (all headings) as changed: the next update recomputes them."""
        if self._dirty is None:
            self._dirty = [y0, y1, x0, x1]
        else:
            d = self._dirty
            self._dirty = [min(d[0], y0), max(d[1], y1), min(d[2], x0), max(d[3], x1)]

    def _kernel_spec(self):
        """Return the lattice tables and inputs of :func:`neurodyn_nav.core.kernel.update`."""
        spec = getattr(self, '_spec', None)
        if spec is None:
            n = self.n_theta
            tables = {name: np.zeros((n, 6), dtype=np.int64) for name in ('dx', 'dy', 'k2', 'oi')}
            weights = np.zeros((n, 6))
            nslots = np.zeros(n, dtype=np.int64)
            for k in range(n):
                for s, (_, dx, dy, k2, w, oi) in enumerate(self._lookup[k]):
                    tables['dx'][k, s], tables['dy'][k, s] = dx, dy
                    tables['k2'][k, s], tables['oi'][k, s] = k2, oi
                    weights[k, s] = w
                nslots[k] = len(self._lookup[k])
            spec = self._spec = dict(tables, w=weights, nslots=nslots, pad=self._pad,
                                     decay=self._decay, gain=self._gain, E=float(self.params.E),
                                     skip_tol=float(self.params.skip_tol))
        spec['threads'] = self._threads
        use_free = self._free is not None
        spec['free'] = self._free if use_free else np.ones((1, 1, 1), dtype=bool)
        spec['use_free'] = use_free
        spec['obstacles'] = self._obstacles
        spec['free_padded'] = self._free_padded
        spec['obstacles_padded'] = self._obstacles_padded
        if self._target_cell is None:
            spec['target_k'], spec['tx'], spec['ty'] = -2, 0, 0
        else:
            spec['tx'], spec['ty'] = self._target_cell
            spec['target_k'] = -1 if self._target_heading is None else self._target_heading
        return spec

    def _update_box(self):
        """
        Return the cells ``(y0, y1, x0, x1)`` the next update recomputes, or None (nothing moved).

        Last update's changes grown by one motion, clipped to the grid (work skipping); with
        nothing to recompute the update's statistics are zero.
        """
        if self._dirty is None:
            self.last_delta = 0.0
            self.last_new_positive = 0
            return None
        g, pad = self.geometry, self._pad
        y0, y1, x0, x1 = self._dirty
        return max(0, y0 - pad), min(g.ny, y1 + pad), max(0, x0 - pad), min(g.nx, x1 + pad)

    def _update_ext(self):
        """
        One update in the extended-exponent representation, over the region that can change.

        The same work skipping as :meth:`_update_log`: only the bounding box of last update's
        changes, grown by one motion, is recomputed.
        """
        box = self._update_box()
        if box is None:
            return
        kernel = self.params.kernel
        self._dirty, self.last_delta, self.last_new_positive, state = ext_kernel.update(
            self._state, self._exponent, box, self._kernel_spec(),
            use_numba=kernel in ('auto', 'numba'), wait=kernel == 'numba')
        self._state, self._exponent = state  # a full update swaps buffers (no copy)

    def _update_log(self):
        """
        One update in the log domain, over the region that can change.

        A neuron whose own value and whose neighbours' values did not change in the last update
        gets exactly the same result again, so only the bounding box of last update's changes,
        grown by one motion, is recomputed. The result is bit-identical to a full update.
        """
        box = self._update_box()
        if box is None:
            return
        pad = self._pad
        y0, y1, x0, x1 = box
        E = self.params.E
        log_gain = math.log(self._gain)
        log_decay = math.log(self._decay) if self._decay > 0.0 else -math.inf
        log_input = log_gain + math.log(E)
        logmag, pos, negative = self._state, self._positive, self._negative
        obstacles = self._obstacles[y0:y1, x0:x1]
        any_obstacle = bool(obstacles.any())
        changed = np.zeros((y1 - y0, x1 - x0), dtype=bool)
        delta, new_positive = 0.0, 0
        results = []
        skip_tol = self.params.skip_tol
        for k in range(self.n_theta):
            old = logmag[k, pad + y0:pad + y1, pad + x0:pad + x1]
            old_pos = pos[k, pad + y0:pad + y1, pad + x0:pad + x1]
            old_neg = negative[k, y0:y1, x0:x1]
            # ln of gain*(sum_j w_ij [x_j]^+ + (a/gain) [x_i]^+): one log-sum-exp of 7 terms.
            terms = [pos[k2, pad + y0 + dy:pad + y1 + dy, pad + x0 + dx:pad + x1 + dx]
                     + math.log(w) for _, dx, dy, k2, w, _ in self._lookup[k]]
            if self._free is not None:
                for term, (*_, oi) in zip(terms, self._lookup[k]):
                    term[~self._free[oi, y0:y1, x0:x1]] = -np.inf
            if log_decay > -math.inf:
                terms.append(old_pos + (log_decay - log_gain))
            top = terms[0].copy()
            for term in terms[1:]:
                np.maximum(top, term, out=top)
            empty = top == -np.inf
            top[empty] = 0.0
            acc = np.zeros_like(top)
            for term in terms:
                term -= top
                np.exp(term, out=term)
                acc += term
            with np.errstate(divide='ignore'):
                np.log(acc, out=acc)
            acc += top + log_gain
            acc[empty] = -np.inf
            new = acc
            if self._target is not None:
                tk, tiy, tix = self._target
                sel = (tk == k) & (tiy >= y0) & (tiy < y1) & (tix >= x0) & (tix < x1)
                if sel.any():
                    ty, tx = tiy[sel] - y0, tix[sel] - x0
                    new[ty, tx] = np.logaddexp(new[ty, tx], log_input)
            # Negative contributions: a*|x_i| where x_i < 0, gain*E at obstacle neurons.
            new_neg = np.zeros_like(old_neg)
            sub = old_neg | obstacles if any_obstacle else old_neg
            if sub.any():
                neg = np.where(old_neg[sub], old[sub] + log_decay, -np.inf)
                if any_obstacle:
                    hit = obstacles[sub]
                    neg[hit] = np.logaddexp(neg[hit], log_input)
                p_sel = new[sub]
                wins = p_sel > neg
                with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
                    mag = np.where(wins, p_sel + np.log1p(-np.exp(neg - p_sel)),
                                   neg + np.log1p(-np.exp(p_sel - neg)))
                mag[p_sel == neg] = -np.inf
                new[sub] = mag
                new_neg[sub] = ~wins & (mag > -np.inf)
            new_pos = np.where(new_neg, -np.inf, new)
            was_positive = old_pos > -np.inf
            now_positive = new_pos > -np.inf
            both = was_positive & now_positive
            if both.any():
                delta = max(delta, float(np.abs(new_pos[both] - old_pos[both]).max()))
            new_positive += int(np.count_nonzero(now_positive & ~was_positive))
            if skip_tol > 0.0:
                with np.errstate(invalid='ignore'):
                    moved = (new != old) & ~(np.abs(new - old) <= skip_tol)
            else:
                moved = new != old
            changed |= moved | (new_neg != old_neg)
            results.append((new, new_pos, new_neg))
        # Write after all headings are computed (a Jacobi update, not Gauss-Seidel).
        for k, (new, new_pos, new_neg) in enumerate(results):
            logmag[k, pad + y0:pad + y1, pad + x0:pad + x1] = new
            pos[k, pad + y0:pad + y1, pad + x0:pad + x1] = new_pos
            negative[k, y0:y1, x0:x1] = new_neg
        self.last_delta = delta
        self.last_new_positive = new_positive
        rows = np.flatnonzero(changed.any(axis=1))
        if rows.size == 0:
            self._dirty = None
        else:
            cols = np.flatnonzero(changed.any(axis=0))
            self._dirty = [y0 + int(rows[0]), y0 + int(rows[-1]) + 1,
                           x0 + int(cols[0]), x0 + int(cols[-1]) + 1]

    @property
    def inputs_unsettled(self):
        """
        Return True while an update would still move a field that has only its obstacles' input.

        Obstacle neurons are negative and feed nobody (``[x_j]^+``), so the updates of a field
        that no target has ever fed settle within a few steps (4 on the house) and then have
        nothing to recompute (work skipping, the log-domain forms). False once a target has fed
        it (its decaying activity never stops moving), in the plain form (no work skipping:
        every update costs a full sweep), and while the numba kernel is loading (the numpy
        twin would take the whole grid in the caller's thread; nothing waits for this).
        """
        if self._fed or self._repr == 'plain' or self._dirty is None:
            return False
        return not (self._repr == 'ext' and self.params.kernel in ('auto', 'numba')
                    and ext_kernel.numba_kernel() is None and ext_kernel.numba_error() is None
                    and ext_kernel.numba_available())

    @property
    def settled(self):
        """Return True when the last update made no neuron newly positive, moved ln(x) < tol."""
        return (self.iterations > 0 and self.last_new_positive == 0
                and self.last_delta < self.params.settle_tol)

    @property
    def ms_per_update(self):
        """Mean wall time of one update so far [ms]."""
        return 1000.0 * self.update_seconds / self.iterations if self.iterations else 0.0

    # ----------------------------------------------------------------------------- read-out
    def log_activity(self):
        """Return ``ln(x)`` for positive neurons and -inf elsewhere, ``[k, iy, ix]`` (a copy)."""
        interior = self._interior()
        if self._repr == 'ext':
            p, g = self._pad, self.geometry
            exponent = self._exponent[:, p:p + g.ny, p:p + g.nx]
            with np.errstate(divide='ignore', invalid='ignore'):
                return np.where(interior > 0.0,
                                np.log(interior) + exponent * math.log(2.0), -np.inf)
        if self._repr == 'logsumexp':
            p, g = self._pad, self.geometry
            return self._positive[:, p:p + g.ny, p:p + g.nx].copy()
        with np.errstate(divide='ignore'):
            return np.where(interior > 0, np.log(np.maximum(interior, 1e-320)), -np.inf)

    def activity(self):
        """Return the activity ``x`` itself, ``[k, iy, ix]`` (float64: may underflow to 0)."""
        interior = self._interior()
        if self._repr == 'ext':
            p, g = self._pad, self.geometry
            return np.ldexp(interior, self._exponent[:, p:p + g.ny, p:p + g.nx])
        if self._repr == 'plain':
            return interior.copy()
        out = np.exp(interior)
        out[self._negative] *= -1.0
        return out

    def _value(self, k, iy, ix):
        """Return a comparable value of a neuron: ln(x) if x > 0 else -inf."""
        if self._repr == 'logsumexp':
            return float(self._positive[k, iy + self._pad, ix + self._pad])
        value = self._state[k, iy + self._pad, ix + self._pad]
        if self._repr == 'ext':
            if value <= 0.0:
                return -math.inf
            return math.log(value) + int(self._exponent[k, iy + self._pad, ix + self._pad]) * \
                math.log(2.0)
        return math.log(value) if value > 0.0 else -math.inf

    def neighbours(self, neuron):
        """
        Yield ``(slot, neighbour)`` for the connected motions from ``neuron``.

        With ``corner_safe`` (decision 9) these are the motions whose segment touches no obstacle
        cell; from a neuron inside an obstacle cell (a robot inside the inflation), the motions
        whose segment touches no obstacle cell besides that start cell, so that it can get out.
        Without ``corner_safe``, every motion that stays on the map (the paper's lattice).
        """
        k, iy, ix = neuron
        nx, ny = self.geometry.nx, self.geometry.ny
        escape = self._free is not None and bool(self._obstacles[iy, ix])
        for slot, dx, dy, k2, _, oi in self._lookup[k]:
            jx, jy = ix + dx, iy + dy
            if not (0 <= jx < nx and 0 <= jy < ny):
                continue
            if escape:
                if any(self._obstacles[iy + cy, ix + cx] for cx, cy in self._segments[oi]
                       if (cx, cy) != (0, 0)):
                    continue
            elif self._free is not None and not self._free[oi, iy, ix]:
                continue
            yield slot, (k2, jy, jx)

    def next_location(self, neuron):
        """
        Return the command location of eqn (7): the neighbour with the largest activity.

        The neighbour ``j`` with the largest ``rho_ij x_j``: ``rho = 1`` for forward motions and
        ``1/reverse_penalty`` for backward ones (decision 18; with the penalty 1 this is the
        paper's ``argmax x_j``). None when no free neighbour has positive activity.

        Obstacle neurons are never chosen; ties go to the first motion in
        :data:`~neurodyn_nav.core.lattice.MOTION_NAMES` order.
        """
        best, best_value = None, -math.inf
        preference = self._log_preference[neuron[0]]
        for slot, candidate in self.neighbours(neuron):
            if self._obstacles[candidate[1], candidate[2]]:
                continue
            value = self._value(*candidate) + preference[slot]
            if value > best_value:
                best, best_value = candidate, value
        return best

    def rollout(self, neuron, steps):
        """
        Repeat the ascent from ``neuron`` up to ``steps`` times; return the neurons visited.

        The list starts with ``neuron``; it stops early at the target, at a neuron with no
        positive neighbour, or where the ascent would revisit a neuron.
        """
        path = [tuple(int(v) for v in neuron)]
        seen = {path[0]}
        for _ in range(int(steps)):
            if self.at_target(path[-1]):
                break
            nxt = self.next_location(path[-1])
            if nxt is None or nxt in seen:
                break
            path.append(nxt)
            seen.add(nxt)
        return path
