"""
The field's update in the extended-exponent representation: a numba kernel and a numpy twin.

Each neuron stores ``x = m * 2**e``: a float64 mantissa ``m`` (``1 <= |m| < 2**64``, or 0) and
an int32 exponent ``e``, a multiple of 64 (:data:`ZERO_EXP` where ``x = 0``): one block of 64
binary orders of magnitude, about 19 hops of the paper's field. One
update of eqn (6) (exponential Euler, docs/planner.md decision 4) is, per neuron ``i``,

    x_i <- a x_i + g (sum_j w_ij [x_j]^+ + I_i)

computed exactly as the plain float64 form computes it (the same terms, added in the same order),
but with every term first scaled by a power of two (relative to the neuron's own block, where
the neighbours are in the same or the next block, else relative to the largest block among the
terms). Scaling by a power of two is exact, so the result equals the plain form's bit for bit
wherever float64 suffices, and it cannot underflow: far from the target only the exponents grow
negative. No ``exp``/``log`` per term, unlike the log-sum-exp form; the common case is a plain
stencil with a factor 1 or ``2**+-64`` per term.

:func:`update` runs the numba kernel when it is compiled and the numpy twin otherwise; both do the
same floating-point operations in the same order and give identical results (tested). numba is
optional: :func:`start_compile` compiles (or loads from numba's cache) in a background thread so
that the compile stays out of a node's cold start; until it is ready the numpy twin runs.
"""

import math
import threading

import numpy as np

#: Exponent of a neuron whose activity is exactly 0.
ZERO_EXP = -(1 << 30)

_lock = threading.Lock()
_ready = threading.Event()
_thread = None
_numba_kernel = None
_numba_error = None


def numba_available():
    """Return True when numba can be imported (without importing it)."""
    import importlib.util
    return importlib.util.find_spec('numba') is not None


def start_compile():
    """Start compiling the numba kernel in a background thread (idempotent)."""
    global _thread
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


def _compile():
    global _numba_kernel, _numba_error
    try:
        import numba
        kernel = numba.njit(cache=True, nogil=True, error_model='numpy')(_kernel_python)
        spec = _dummy_spec()
        m = np.zeros((4, 3, 3))
        e = np.full((4, 3, 3), ZERO_EXP, dtype=np.int32)
        kernel(m, e, *spec)  # compile (or load from the cache) now, not on the first update
        _numba_kernel = kernel
    except Exception as error:  # numba missing or unusable: the numpy twin runs
        _numba_error = f'{type(error).__name__}: {error}'
    finally:
        _ready.set()


def _dummy_spec():
    one = np.zeros((4, 1), dtype=np.int64)
    return (1, 0, 1, 0, 1, one, one, one, np.ones((4, 1)), one, np.ones(4, dtype=np.int64),
            np.ones((1, 1, 1), dtype=np.bool_), False, np.zeros((1, 1), dtype=np.bool_),
            -2, 0, 0, 0.5, 0.05, 100.0, 0.0, 1.0, 1.0, np.zeros(2), np.zeros(6, dtype=np.int64))


TWO64 = math.ldexp(1.0, 64)
INV64 = math.ldexp(1.0, -64)
NAN = math.nan


def _kernel_python(m, e, pad, y0, y1, x0, x1, dxs, dys, k2s, ws, ois, nslots, free, use_free,
                   obstacles, target_k, tx, ty, decay, gain, E, skip_tol, lo, hi, ratios,
                   counts):
    """
    One Jacobi update of cells ``[y0:y1, x0:x1]`` (all headings), in place; numba compiles it.

    Row by row, motion by motion (contiguous rows, as a plain stencil): every term is scaled
    relative to the neuron's own exponent block, which is exact when each neighbour's block is
    the same or one block away (a factor 1 or ``2**+-64``). Other neurons (a new activity front,
    zero activity, an input far from the neuron's block, a result outside the next blocks) are
    recomputed by the general rule of :func:`_numpy_update`. ``ratios`` gets (largest, smallest)
    ``x_new / x_old`` over neurons positive before and after; ``counts`` gets (new positives,
    moved, my0, my1, mx0, mx1), the box of the neurons that moved.
    """
    n_theta = m.shape[0]
    h, w = y1 - y0, x1 - x0
    out_m = np.empty((n_theta, h, w))
    out_e = np.empty((n_theta, h, w), dtype=np.int32)
    lateral = np.empty(w)
    slow = np.empty(w, dtype=np.bool_)
    rmax, rmin = -1.0, math.inf
    new_positive, moved = 0, 0
    my0, my1, mx0, mx1 = y1, y0, x1, x0
    e_block = 64 * ((math.frexp(E)[1] - 1) // 64)
    for k in range(n_theta):
        ns = nslots[k]
        targeted = target_k == -1 or target_k == k
        for iy in range(y0, y1):
            py = iy + pad
            for c in range(w):
                lateral[c] = 0.0
                slow[c] = m[k, py, x0 + c + pad] == 0.0
            for s in range(ns):
                k2, dx, dy, oi, weight = k2s[k, s], dxs[k, s], dys[k, s], ois[k, s], ws[k, s]
                for c in range(w):
                    px = x0 + c + pad
                    mj = m[k2, py + dy, px + dx]
                    d = e[k2, py + dy, px + dx] - e[k, py, px]
                    # a neighbour two or more blocks away makes the sum NaN: the general rule
                    f = 1.0 if d == 0 else (INV64 if d == -64 else (TWO64 if d == 64 else NAN))
                    if mj > 0.0 and (not use_free or free[oi, iy, x0 + c]):
                        lateral[c] += (weight * mj) * f
            # the common case, branch-free over the row: factor 1 or 2**+-64 per term
            for c in range(w):
                ix = x0 + c
                px = ix + pad
                mi, ei = m[k, py, px], e[k, py, px]
                d = e_block - ei
                fe_in = 1.0 if d == 0 else (INV64 if d == -64 else (TWO64 if d == 64 else 0.0))
                is_target = targeted and iy == ty and ix == tx
                is_obstacle = obstacles[iy, ix]
                total = lateral[c]
                total = total + E * fe_in if is_target else total
                total = total - E * fe_in if is_obstacle else total
                value = decay * mi + gain * total if decay > 0.0 else gain * total
                size = abs(value)
                up = INV64 <= size < 1.0
                down = TWO64 <= size < TWO64 * TWO64
                nm = value * TWO64 if up else (value * INV64 if down else value)
                ne = ei - 64 if up else (ei + 64 if down else ei)
                out_m[k, iy - y0, c] = nm
                out_e[k, iy - y0, c] = ne
                slow[c] = slow[c] or ((is_target or is_obstacle) and fe_in == 0.0) or not (
                    up or down or 1.0 <= size < TWO64)
            for c in range(w):
                if not slow[c]:
                    continue
                ix = x0 + c
                px = ix + pad
                mi, ei = m[k, py, px], e[k, py, px]
                is_target = targeted and iy == ty and ix == tx
                is_obstacle = obstacles[iy, ix]
                nm, ne = 0.0, ZERO_EXP
                # the general rule: reference = the largest block among the terms
                ref = ZERO_EXP
                if decay > 0.0 and mi != 0.0:
                    ref = ei
                if (is_target or is_obstacle) and e_block > ref:
                    ref = e_block
                for s in range(ns):
                    if use_free and not free[ois[k, s], iy, ix]:
                        continue
                    jk, jy, jx = k2s[k, s], py + dys[k, s], px + dxs[k, s]
                    if m[jk, jy, jx] > 0.0 and e[jk, jy, jx] > ref:
                        ref = e[jk, jy, jx]
                if ref != ZERO_EXP:
                    total = 0.0
                    for s in range(ns):
                        if use_free and not free[ois[k, s], iy, ix]:
                            continue
                        jk, jy, jx = k2s[k, s], py + dys[k, s], px + dxs[k, s]
                        if m[jk, jy, jx] > 0.0:
                            total += math.ldexp(ws[k, s] * m[jk, jy, jx], e[jk, jy, jx] - ref)
                    if is_target:
                        total += math.ldexp(E, e_block - ref)
                    if is_obstacle:
                        total -= math.ldexp(E, e_block - ref)
                    if decay > 0.0:
                        value = decay * math.ldexp(mi, ei - ref) + gain * total
                    else:
                        value = gain * total
                    if value != 0.0:
                        nm, fe = math.frexp(value)
                        b = 64 * ((fe - 1) // 64)
                        nm, ne = math.ldexp(value, -b), ref + b
                out_m[k, iy - y0, c] = nm
                out_e[k, iy - y0, c] = ne
            # bookkeeping, branch-free reductions over the row
            row_moved = False
            for c in range(w):
                ix = x0 + c
                px = ix + pad
                mi, ei = m[k, py, px], e[k, py, px]
                nm, ne = out_m[k, iy - y0, c], out_e[k, iy - y0, c]
                differ = nm != mi or ne != ei
                new_positive += 1 if differ and nm > 0.0 and not mi > 0.0 else 0
                same_sign = (nm > 0.0 and mi > 0.0) or (nm < 0.0 and mi < 0.0)
                d = ne - ei
                q = nm / mi if same_sign else 0.0
                ratio = q if d == 0 else (q * TWO64 if d == 64 else (
                    q * INV64 if d == -64 else (math.inf if d > 0 else 0.0)))
                both = differ and nm > 0.0 and mi > 0.0
                rmax = max(rmax, ratio if both else -1.0)
                rmin = min(rmin, ratio if both else math.inf)
                quiet = skip_tol > 0.0 and same_sign and lo <= ratio <= hi
                hit = differ and not quiet
                moved += 1 if hit else 0
                mx0 = min(mx0, ix if hit else x1)
                mx1 = max(mx1, ix + 1 if hit else x0)
                row_moved = row_moved or hit
            if row_moved:
                my0, my1 = min(my0, iy), max(my1, iy + 1)
    for k in range(n_theta):
        for iy in range(h):
            for ix in range(w):
                m[k, pad + y0 + iy, pad + x0 + ix] = out_m[k, iy, ix]
                e[k, pad + y0 + iy, pad + x0 + ix] = out_e[k, iy, ix]
    ratios[0], ratios[1] = rmax, rmin
    counts[0], counts[1] = new_positive, moved
    counts[2], counts[3], counts[4], counts[5] = my0, my1, mx0, mx1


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
    e_block = 64 * ((math.frexp(E)[1] - 1) // 64)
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
            total[target] += np.ldexp(E, e_block - ref[target])
        if any_obstacle:
            total[obst] -= np.ldexp(E, e_block - ref[obst])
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
    Run one update of the cells in ``box = (y0, y1, x0, x1)``; return ``(moved box, delta, new)``.

    ``spec`` is a dict of the lattice tables and inputs (see :class:`NeuralField`). The moved box
    is None when no neuron moved by more than ``skip_tol`` in ln(x); ``delta`` is the largest
    change of ln(x) over neurons positive before and after; ``new`` the count of new positives.
    """
    y0, y1, x0, x1 = box
    ratios = np.zeros(2)
    counts = np.zeros(6, dtype=np.int64)
    skip_tol = spec['skip_tol']
    lo, hi = math.exp(-skip_tol), math.exp(skip_tol)
    args = (m, e, spec['pad'], y0, y1, x0, x1, spec['dx'], spec['dy'], spec['k2'], spec['w'],
            spec['oi'], spec['nslots'], spec['free'], spec['use_free'], spec['obstacles'],
            spec['target_k'], spec['tx'], spec['ty'], spec['decay'], spec['gain'], spec['E'],
            skip_tol, lo, hi, ratios, counts)
    kernel = numba_kernel(wait=wait) if use_numba else None
    if kernel is not None:
        kernel(*args)
    else:
        _numpy_update(*args)
    rmax, rmin = float(ratios[0]), float(ratios[1])
    delta = 0.0
    if rmax > 0.0:
        delta = max(math.log(rmax) if rmax < math.inf else math.inf,
                    -math.log(rmin) if rmin > 0.0 else math.inf)
    moved_box = None
    if counts[1] > 0:
        moved_box = [int(counts[2]), int(counts[3]), int(counts[4]), int(counts[5])]
    return moved_box, delta, int(counts[0])
