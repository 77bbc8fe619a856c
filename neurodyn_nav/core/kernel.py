"""
The field's update in the extended-exponent representation: a numba kernel and a numpy twin.

Each neuron stores ``x = m * 2**e``: a float64 mantissa ``m`` (``1 <= |m| < 2**64``, or 0) and
an int32 exponent ``e``, a multiple of 64 (:data:`ZERO_EXP` where ``x = 0``): one block of 64
binary orders of magnitude, about 19 hops of the paper's field. One
update of eqn (6) (exponential Euler, docs/planner.md decision 4) is, per neuron ``i``,

    x_i <- a x_i + g (sum_j w_ij [x_j]^+ + I_i)

computed exactly as the plain float64 form computes it (the same terms, added in the same order),
but with every term first scaled by a power of two (relative to the neuron's own block, where
the terms are within 448 binary orders of it, else relative to the largest block among the
terms). Scaling by a power of two is exact, so the result equals the plain form's bit for bit
wherever float64 suffices, and it cannot underflow: far from the target only the exponents grow
negative. No ``exp``/``log`` per term, unlike the log-sum-exp form; the common case is a plain
stencil with a factor ``2**d`` per term, built from its bits.

:func:`update` runs the numba kernel (:mod:`neurodyn_nav.core.kernel_numba`) when it is compiled
and the numpy twin otherwise; both do the same floating-point operations in the same order and
give identical results (tested). numba is
optional: :func:`start_compile` compiles (or loads from numba's cache) in a background thread so
that the compile stays out of a node's cold start; until it is ready the numpy twin runs.
"""

import math
import threading

import numpy as np

#: Exponent of a neuron whose activity is exactly 0.
ZERO_EXP = -(1 << 30)

_lock = threading.Lock()
_parallel_lock = threading.Lock()
#: A box of at least this many neurons runs on numba's threads (``kernel_threads`` 0); on two
#: cores the threads took 0.65-0.72 x the serial time from 11 000 neurons up, 0.77-0.84 x below
#: (docs/planner.md, 19), and a launch costs more on a machine with many cores.
PARALLEL_NEURONS = 20_000
_ready = threading.Event()
_thread = None
_parallel_ready = threading.Event()
_parallel_thread = None
_parallel_ok = False
_numba_kernel = None
_numba_error = None


def numba_available():
    """Return True when numba can be imported (without importing it)."""
    import importlib.util
    return importlib.util.find_spec('numba') is not None


def start_compile():
    """Start compiling the numba kernel in a background thread (idempotent)."""
    global _thread
    if _thread is not None:  # every update asks: no lock once started
        return
    with _lock:
        if _thread is None:
            _thread = threading.Thread(target=_compile, name='neurodyn-kernel-compile',
                                       daemon=True)
            _thread.start()


def numba_kernel(*, wait=False):
    """Return the compiled numba kernel, or None (not compiled yet, or numba missing)."""
    start_compile()
    if wait:
        _ready.wait()
    return _numba_kernel


def numba_error():
    """Return why the numba kernel is not available (None when it is, or not known yet)."""
    return _numba_error


def _warm_args():
    m = np.zeros((4, 3, 3))
    e = np.full((4, 3, 3), ZERO_EXP, dtype=np.int32)
    return (m, e) + _dummy_spec() + _workspace(4, 9) + (True,)


def _compile():
    global _numba_kernel, _numba_error
    try:
        from neurodyn_nav.core import kernel_numba
        # compile (or load from numba's cache) now, not on the first update; the threaded
        # kernel only for fields that use it (start_parallel_compile: it doubles the compile)
        kernel_numba.update_serial(*_warm_args())
        spec = _dummy_spec()
        reach = np.zeros((4, 3, 3), dtype=np.bool_)
        kernel_numba.grow_reach(reach, reach.copy(), *spec[:5], *spec[5:8], spec[9], spec[10],
                                *spec[11:13], np.zeros(4, dtype=np.int64))
        m, e = _warm_args()[:2]
        kernel_numba.sweep(m, e, 0, 1, 1, *spec[5:8], spec[8], spec[9], spec[10],
                           np.ones((1, 3, 3), dtype=np.bool_),
                           np.zeros((3, 3), dtype=np.bool_), -1, 0, 0, 0.5, 0.1, 1.0, 0,
                           np.zeros(3))
        _numba_kernel = kernel_numba
    except Exception as error:  # numba missing or unusable: the numpy twin runs
        _numba_error = f'{type(error).__name__}: {error}'
    finally:
        _ready.set()


def start_parallel_compile():
    """Start compiling the threaded kernel (``kernel_threads`` or ``spread_threads`` 0), once."""
    global _parallel_thread
    with _lock:
        if _parallel_thread is None:
            _parallel_thread = threading.Thread(target=_compile_parallel, daemon=True,
                                                name='neurodyn-kernel-compile-threads')
            _parallel_thread.start()


def parallel_ready(*, wait=False):
    """Return True when the threaded kernel is compiled (starting its compile if need be)."""
    start_parallel_compile()
    if wait:
        _parallel_ready.wait()
    return _parallel_ok


def _compile_parallel():
    global _parallel_ok
    try:
        kernel = numba_kernel(wait=True)
        if kernel is not None:
            kernel.update_parallel(*_warm_args())
            _parallel_ok = True
    except Exception:  # noqa: B902 - without it the serial kernel runs
        _parallel_ok = False
    finally:
        _parallel_ready.set()


def warm():
    """
    Compile every numba kernel into numba's cache now and return the seconds it took.

    ``make build`` runs it once for the source tree and once for the installed package, so that
    the nodes and the tests load the kernels (about 1 s) instead of compiling them (15-30 s of
    CPU each, on a machine that runs the other nodes).
    """
    import time
    began = time.perf_counter()
    if numba_kernel(wait=True) is None:
        raise RuntimeError(f'the numba kernel did not compile: {numba_error()}')
    parallel_ready(wait=True)
    return time.perf_counter() - began


def _aligned(size, dtype):
    """Return an uninitialised array of ``size`` items whose data starts on 64 bytes."""
    itemsize = np.dtype(dtype).itemsize
    raw = np.empty(size * itemsize + 64, dtype=np.uint8)
    start = -raw.ctypes.data % 64
    return raw[start:start + size * itemsize].view(dtype)


def _workspace(n_theta, size, spec=None):
    """
    Return the numba kernel's scratch arrays: new planes ``[k, flat padded index]``, statistics.

    Then a plane's scratch (``lateral``, ``eref``, ``slow_at``, ``hit_at``: one padded plane
    each). Sized for the whole padded grid once and kept in ``spec``, so that an update allocates
    nothing. The new planes start as an empty state (the padding stays so): after a full update
    they become the state and the old state the scratch (:func:`update`).
    """
    work = spec.get('_work') if spec is not None else None
    if work is None or work[0].shape != (n_theta, size):
        work = (np.zeros((n_theta, size)), np.full((n_theta, size), ZERO_EXP, dtype=np.int32),
                np.empty((n_theta, 9)), _aligned(size, np.float64), _aligned(size, np.int64),
                _aligned(size, np.uint8), _aligned(size, np.uint8))
        if spec is not None:
            spec['_work'] = work
    return work


def _dummy_spec():
    one = np.zeros((4, 1), dtype=np.int64)
    return (1, 0, 1, 0, 1, one, one, one, np.ones((4, 1)), one, np.ones(4, dtype=np.int64),
            np.zeros((1, 3, 3), dtype=np.bool_), np.zeros((3, 3), dtype=np.bool_),
            -2, 0, 0, 0.5, 0.05, 100.0, 0.0, 1.0, 1.0, 0, np.zeros(2), np.zeros(7, dtype=np.int64))


TWO64 = math.ldexp(1.0, 64)
INV64 = math.ldexp(1.0, -64)


def exponent_block(value):
    """Return the exponent block (a multiple of 64) of a positive float ``value``."""
    return 64 * ((math.frexp(value)[1] - 1) // 64)


def _numpy_update(m, e, pad, y0, y1, x0, x1, dxs, dys, k2s, ws, ois, nslots, free, use_free,
                  obstacles, target_k, tx, ty, decay, gain, E, skip_tol, lo, hi, ratios,
                  counts):
    """
    Run the numpy twin of the kernel: the general rule for every neuron, whole planes at once.

    Each neuron's terms are scaled relative to the largest exponent block among them; the sum
    is the plain form's sum times a power of two, so it equals the kernel's result (which
    scales relative to the neuron's own block where that is exact) in every bit.
    """
    n_theta = m.shape[0]
    e_block = exponent_block(E)
    region = (slice(pad + y0, pad + y1), slice(pad + x0, pad + x1))
    obst = obstacles[y0:y1, x0:x1]
    any_obstacle = bool(obst.any())
    results = []
    rmax, rmin = -1.0, math.inf
    new_positive, moved_any = 0, np.zeros((y1 - y0, x1 - x0), dtype=bool)
    for k in range(n_theta):
        terms = []
        ref = np.full((y1 - y0, x1 - x0), ZERO_EXP, dtype=np.int64)
        for s in range(nslots[k]):
            k2, dx, dy = k2s[k, s], dxs[k, s], dys[k, s]
            mj = m[k2, pad + y0 + dy:pad + y1 + dy, pad + x0 + dx:pad + x1 + dx]
            ej = e[k2, pad + y0 + dy:pad + y1 + dy, pad + x0 + dx:pad + x1 + dx]
            ok = mj > 0.0
            if use_free:
                ok &= free[ois[k, s], y0:y1, x0:x1]
            ej = np.where(ok, ej, ZERO_EXP).astype(np.int64)
            np.maximum(ref, ej, out=ref)
            terms.append((ws[k, s], np.where(ok, mj, 0.0), ej))
        mi, ei = m[k][region], e[k][region].astype(np.int64)
        if decay > 0.0:
            np.maximum(ref, np.where(mi != 0.0, ei, ZERO_EXP), out=ref)
        target = np.zeros_like(obst)
        if target_k in (-1, k) and y0 <= ty < y1 and x0 <= tx < x1:
            target[ty - y0, tx - x0] = True
        inputs = target | obst
        ref[inputs] = np.maximum(ref[inputs], e_block)
        empty = ref == ZERO_EXP
        total = np.zeros(ref.shape)
        for weight, mj, ej in terms:
            total += np.ldexp(weight * mj, ej - ref)
        if target.any():
            total[target] += np.ldexp(E, -ref[target])  # ref >= e_block: below 2**64
        if any_obstacle:
            total[obst] -= np.ldexp(E, -ref[obst])
        if decay > 0.0:
            value = decay * np.ldexp(mi, ei - ref) + gain * total
        else:
            value = gain * total
        value[empty] = 0.0
        _, fe = np.frexp(value)
        block = 64 * ((fe.astype(np.int64) - 1) // 64)
        nm = np.where(value != 0.0, np.ldexp(value, -block), 0.0)
        ne = np.where(value != 0.0, ref + block, ZERO_EXP).astype(np.int32)
        differ = (nm != mi) | (ne != ei)
        new_positive += int(np.count_nonzero(differ & (nm > 0.0) & ~(mi > 0.0)))
        same_sign = differ & (((nm > 0.0) & (mi > 0.0)) | ((nm < 0.0) & (mi < 0.0)))
        d = ne[same_sign].astype(np.int64) - ei[same_sign]
        q = nm[same_sign] / mi[same_sign]
        # as the kernel: a change of more than one block counts as an infinite ratio (or 0)
        ratio = np.where(d == 0, q, np.where(d == 64, q * TWO64, np.where(
            d == -64, q * INV64, np.where(d > 0, math.inf, 0.0))))
        positive = (nm[same_sign] > 0.0)
        if positive.any():
            rmax = max(rmax, float(ratio[positive].max()))
            rmin = min(rmin, float(ratio[positive].min()))
        moved = differ.copy()
        if skip_tol > 0.0:
            quiet = np.zeros_like(moved)
            quiet[same_sign] = (lo <= ratio) & (ratio <= hi)
            moved &= ~quiet
        moved_any |= moved
        results.append((nm, ne))
    for k, (nm, ne) in enumerate(results):
        m[k][region] = nm
        e[k][region] = ne
    ratios[0], ratios[1] = rmax, rmin
    rows, cols = np.flatnonzero(moved_any.any(axis=1)), np.flatnonzero(moved_any.any(axis=0))
    counts[0], counts[1] = new_positive, int(np.count_nonzero(moved_any))
    if rows.size:
        counts[2], counts[3] = y0 + rows[0], y0 + rows[-1] + 1
        counts[4], counts[5] = x0 + cols[0], x0 + cols[-1] + 1


def update(m, e, box, spec, *, use_numba=True, wait=False):
    """
    Run one update of the cells in ``box = (y0, y1, x0, x1)``.

    Return ``(moved box, delta, new, (m, e))``. ``spec`` is a dict of the lattice tables and
    inputs (see :class:`NeuralField`). The moved box is None when no neuron moved by more than
    ``skip_tol`` in ln(x); ``delta`` is the largest change of ln(x) over neurons positive before
    and after; ``new`` the count of new positives; ``(m, e)`` the arrays that hold the new state:
    the ones passed, or after a full update of the numba kernel its scratch planes (the buffers
    are swapped instead of copied; the old state becomes the scratch).
    """
    y0, y1, x0, x1 = box
    ratios = np.zeros(2)
    counts = np.zeros(7, dtype=np.int64)
    skip_tol = spec['skip_tol']
    lo, hi = math.exp(-skip_tol), math.exp(skip_tol)
    kernel = numba_kernel(wait=wait) if use_numba else None
    if kernel is None:
        _numpy_update(m, e, spec['pad'], y0, y1, x0, x1, spec['dx'], spec['dy'], spec['k2'],
                      spec['w'], spec['oi'], spec['nslots'], spec['free'], spec['use_free'],
                      spec['obstacles'], spec['target_k'], spec['tx'], spec['ty'],
                      spec['decay'], spec['gain'], spec['E'], skip_tol, lo, hi, ratios, counts)
    else:
        n_theta, pad = m.shape[0], spec['pad']
        work = _workspace(n_theta, m.shape[1] * m.shape[2], spec)
        if 'e_front' not in spec:  # the block of the input E: the first front's
            spec['e_front'] = exponent_block(spec['E'])
        full = (y0, y1, x0, x1) == (0, m.shape[1] - 2 * pad, 0, m.shape[2] - 2 * pad)
        args = (m, e, pad, y0, y1, x0, x1, spec['dx'], spec['dy'], spec['k2'], spec['w'],
                spec['oi'], spec['nslots'], spec['free_padded'], spec['obstacles_padded'],
                spec['target_k'], spec['tx'], spec['ty'], spec['decay'], spec['gain'],
                spec['E'], skip_tol, lo, hi, spec['e_front'], ratios, counts) + work + (not full,)
        if (spec.get('threads', 1) != 1 and n_theta * (y1 - y0) * (x1 - x0) >= PARALLEL_NEURONS
                and parallel_ready(wait=wait) and _parallel_lock.acquire(blocking=False)):
            # numba's workqueue layer takes one launch at a time: a second thread runs serially
            try:
                kernel.update_parallel(*args)
            finally:
                _parallel_lock.release()
        else:
            kernel.update_serial(*args)
        if counts[0] > 0:  # the front's block, a hint for the next update (its neurons at zero)
            spec['e_front'] = int(counts[6])
        if full:  # the new planes are the state; the old state the scratch (no copy)
            spec['_work'] = (m.reshape(work[0].shape), e.reshape(work[1].shape)) + work[2:]
            m, e = work[0].reshape(m.shape), work[1].reshape(e.shape)
    rmax, rmin = float(ratios[0]), float(ratios[1])
    delta = 0.0
    if rmax > 0.0:
        delta = max(math.log(rmax) if rmax < math.inf else math.inf,
                    -math.log(rmin) if rmin > 0.0 else math.inf)
    moved_box = None
    if counts[1] > 0:
        moved_box = [int(counts[2]), int(counts[3]), int(counts[4]), int(counts[5])]
    return moved_box, delta, int(counts[0]), (m, e)
