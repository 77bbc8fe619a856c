"""
The numba kernel of the extended-exponent update (imported in a background thread, decision 19).

:mod:`neurodyn_nav.core.kernel` holds the representation, the numpy twin and the dispatch; this
module is its compiled twin: the same floating-point operations in the same order, so that both
give identical results (tested). Importing numba takes about 1.7 s, so nothing imports this
module but :func:`neurodyn_nav.core.kernel.start_compile`'s thread.

Each heading plane is one task (:func:`plane`): motion by motion, as a plain stencil over
contiguous memory (the padded plane flattened: a box as wide as the grid is one run, the padding
columns between its rows computed as zeros; a narrower box row by row; two motions per pass).
Every term is scaled relative to the neuron's own exponent block by a power of two built from
its bits (:func:`as_float`, branch-free), which gives the general rule's bits wherever every
term is within :data:`WINDOW` binary orders of that block (no scaled product leaves the normal
range); a neuron at zero takes the block of the front instead (a hint from the last update).
The other neurons of the run (a neighbour beyond the window: its factor is NaN, and so the
new value; an input beyond it, a result outside the next blocks) are recomputed by the general
rule of the numpy twin (:func:`general_rule`). The statistics are reduced per run; the ratios,
positive, as int64 bit patterns (which order as the floats do, and vectorize), and booleans are
read as bytes. :func:`update_serial` runs the planes in turn, :func:`update_parallel` on numba's
threads (``prange``); both write the planes' results only after every plane has read the old
state (a Jacobi update). The serial kernel allocates nothing (its caller passes the scratch) and
runs without numba's reference counting (:data:`LEAN`). :func:`grow_reach` is the field's reach
rule (decision 7).
"""

import math

from llvmlite import ir
from neurodyn_nav.core.kernel import INV64, TWO64, ZERO_EXP
import numba
from numba import prange
from numba.core import types
from numba.core.options import DefaultOptions
from numba.extending import intrinsic
import numpy as np

J = {'nogil': True, 'error_model': 'numpy', 'cache': True}
#: The serial kernel allocates nothing (the caller passes every scratch array), so it runs
#: without numba's reference counting: with it, each slice of a run took two atomic operations on
#: its array's count, 64 % of an update's fixed cost (perf; docs/planner.md, 19). ``_nrt`` is
#: numba's own option (in numba since 0.4x); a numba without it keeps the counting.
LEAN = dict(J, _nrt=False) if hasattr(DefaultOptions, '_nrt') else J
#: A term within this many binary orders of its neuron's reference block takes the fast path: in
#: the general rule (reference = the largest block among the terms, at most twice this above the
#: smallest) and here every scaled product stays a normal float64, so both give the same bits.
WINDOW = 448
#: A term beyond the window gets the factor NaN: its neuron's new value is NaN, which the
#: normalisation sends to the general rule (as an infinite or subnormal value).
NAN_BITS = np.int64(0x7FF8000000000000)
BIAS = np.int64(1023)  # the exponent bias of float64


@numba.njit(inline='always', **J)
def beyond(d):
    """Return True when the block difference ``d`` is outside the window (one compare)."""
    return np.uint64(d + WINDOW) > np.uint64(2 * WINDOW)


@intrinsic
def as_bits(typingctx, value):
    """Reinterpret a float64 as an int64 (positive floats order as their bit patterns do)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def as_float(typingctx, bits):
    """Reinterpret an int64 as a float64; the bits ``(d + 1023) << 52`` give ``2**d`` exactly."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())  # one instruction; it vectorizes
    return types.float64(types.int64), codegen


@numba.njit(inline='always', **J)
def term(weight, mj, ej, free, r):
    """Return ``w_ij [x_j]^+`` relative to block ``r`` (0 if masked, NaN beyond the window)."""
    d = np.int64(ej) - r
    fbits = NAN_BITS if beyond(d) else (d + BIAS) << 52
    return (weight * mj) * as_float(fbits) if (mj > 0.0) & (free != 0) else 0.0


@numba.njit(inline='always', **J)
def two_motions(lateral, eref, mi_run, ei_run, e_front, ma, ea, fa, wa, mb, eb, fb, wb, length,
                first):
    """Add two motions' terms to ``lateral``; the first pass also sets it and ``eref``."""
    for c in range(length):
        if first:  # a neuron at zero: the front's block (its own is ZERO_EXP)
            r = np.int64(ei_run[c]) if mi_run[c] != 0.0 else np.int64(e_front)
            eref[c] = r
        else:
            r = eref[c]
        t = term(wa, ma[c], ea[c], fa[c], r)
        total = t if first else lateral[c] + t  # 0.0 + t is t: the terms are >= +0 (or NaN)
        lateral[c] = total + term(wb, mb[c], eb[c], fb[c], r)


@numba.njit(inline='always', **J)  # a call per neuron cost about as much as the rule
def general_rule(m, e, pad, k, iy, ix, dxs, dys, k2s, ws, ois, ns, free, is_target,
                 is_obstacle, decay, gain, E, e_block):
    """Return ``(m, e)`` of neuron (k, iy, ix), every term relative to the largest block."""
    py, px = iy + pad, ix + pad
    mi, ei = m[k, py, px], e[k, py, px]
    nm, ne = 0.0, ZERO_EXP
    ref = ZERO_EXP
    if decay > 0.0 and mi != 0.0:
        ref = ei
    if (is_target or is_obstacle) and e_block > ref:
        ref = e_block
    for s in range(ns):
        if not free[ois[k, s], py, px]:
            continue
        jk, jy, jx = k2s[k, s], py + dys[k, s], px + dxs[k, s]
        if m[jk, jy, jx] > 0.0 and e[jk, jy, jx] > ref:
            ref = e[jk, jy, jx]
    if ref != ZERO_EXP:
        total = 0.0
        for s in range(ns):
            if not free[ois[k, s], py, px]:
                continue
            jk, jy, jx = k2s[k, s], py + dys[k, s], px + dxs[k, s]
            if m[jk, jy, jx] > 0.0:
                total += math.ldexp(ws[k, s] * m[jk, jy, jx], e[jk, jy, jx] - ref)
        if is_target:
            total += math.ldexp(E, -ref)  # ref >= e_block: E 2**-ref < 2**64
        if is_obstacle:
            total -= math.ldexp(E, -ref)
        if decay > 0.0:
            value = decay * math.ldexp(mi, ei - ref) + gain * total
        else:
            value = gain * total
        if value != 0.0:
            nm, fe = math.frexp(value)
            b = 64 * ((fe - 1) // 64)
            nm, ne = math.ldexp(value, -b), ref + b
    return nm, ne


@numba.njit(**LEAN)
def plane(m, e, mf, ef, ff, of, pad, k, y0, y1, x0, x1, dxs, dys, k2s, ws, ois, nslots, free,
          target_k, tx, ty, decay, gain, E, skip_tol, lo, hi, e_front, out_m, out_e, stats,
          lateral, eref, slow_at, hit_at):
    """
    Compute the new values of plane ``k`` over the box into ``out_m[k]``, ``out_e[k]``.

    ``m``, ``e`` and ``free`` (per offset) are padded, ``mf``, ``ef``, ``ff`` and ``of`` (the
    obstacles) the same flattened (:func:`flat`); ``out_*[k]`` is indexed as the flattened padded
    plane. ``lateral``, ``eref``, ``slow_at`` and ``hit_at`` are scratch of at least
    :func:`scratch_size` (``eref``: the block each neuron's terms are relative to).
    ``stats[k]`` gets (largest and smallest ratio, new positives, moved, moved box y0, y1, x0,
    x1, largest exponent of a new positive). A neuron at zero takes its terms relative to block
    ``e_front`` (the front's block, a hint: a neighbour outside the window sends it to the
    general rule, which gives the same bits).
    """
    n_theta, hp, wp = m.shape
    nx = wp - 2 * pad
    full = x0 == 0 and x1 == nx
    n_seg = 1 if full else y1 - y0
    ihi_max = np.int64(0)  # ratios are > 0: their bit patterns order as they do
    ilo_min = np.int64(0x7FF0000000000000)  # inf
    e_block = 64 * ((math.frexp(E)[1] - 1) // 64)  # the input E = E_m 2**e_block
    E_m = math.ldexp(E, -e_block)
    rmax, rmin = -1.0, math.inf
    new_positive, moved = 0, 0
    front = np.int64(ZERO_EXP)
    my0, my1, mx0, mx1 = y1, y0, x1, x0
    ns = nslots[k]
    target_i = (ty + pad) * wp + tx + pad if (target_k == -1 or target_k == k) else -1
    mk, ek, omk, oek = mf[k], ef[k], out_m[k], out_e[k]
    for g in range(n_seg):
        ry0 = y0 if full else y0 + g  # rows of this run
        ry1 = y1 if full else ry0 + 1
        i0 = (ry0 + pad) * wp + x0 + pad
        length = (ry1 - 1 + pad) * wp + x1 + pad - i0
        ei_run = ek[i0:i0 + length]
        mi_run = mk[i0:i0 + length]
        if ns < 2:
            for c in range(length):
                lateral[c] = 0.0
                eref[c] = ei_run[c] if mi_run[c] != 0.0 else e_front
        for s in range(0, ns - 1, 2):  # two motions per pass: fewer passes over lateral
            ka, oa, wa = k2s[k, s], ois[k, s], ws[k, s]
            kb, ob, wb = k2s[k, s + 1], ois[k, s + 1], ws[k, s + 1]
            ja = i0 + dys[k, s] * wp + dxs[k, s]
            jb = i0 + dys[k, s + 1] * wp + dxs[k, s + 1]
            ma, ea, fa = mf[ka, ja:ja + length], ef[ka, ja:ja + length], ff[oa, i0:i0 + length]
            mb, eb, fb = mf[kb, jb:jb + length], ef[kb, jb:jb + length], ff[ob, i0:i0 + length]
            if s == 0:
                two_motions(lateral, eref, mi_run, ei_run, e_front, ma, ea, fa, wa, mb, eb, fb,
                            wb, length, True)
            else:
                two_motions(lateral, eref, mi_run, ei_run, e_front, ma, ea, fa, wa, mb, eb, fb,
                            wb, length, False)
        if ns % 2:
            s = ns - 1
            k2, oi, weight = k2s[k, s], ois[k, s], ws[k, s]
            j0 = i0 + dys[k, s] * wp + dxs[k, s]
            src = mf[k2, j0:j0 + length]
            srce = ef[k2, j0:j0 + length]
            fr = ff[oi, i0:i0 + length]
            for c in range(length):
                lateral[c] += term(weight, src[c], srce[c], fr[c], eref[c])
        obst = of[i0:i0 + length]
        om_run, oe_run = omk[i0:i0 + length], oek[i0:i0 + length]  # not omk[i0 + c]: scatters
        target_c = target_i - i0
        any_slow = False
        seg_moved = 0
        for c in range(length):
            mi, ei = mi_run[c], eref[c]
            d = e_block - ei
            fe_in = as_float((d + BIAS) << 52)  # 2**d, the input's factor where d is not far
            is_target = c == target_c
            is_obstacle = obst[c] != 0
            total = lateral[c]
            total = total + E_m * fe_in if is_target else total
            total = total - E_m * fe_in if is_obstacle else total
            value = decay * mi + gain * total
            # normalised by its bits: b, the block of value (floor of its binary exponent / 64;
            # -16 for 0 or a subnormal, 16 for inf); fast within one block of the reference
            bits = as_bits(value)
            b = (((bits >> 52) & np.int64(0x7FF)) - BIAS) >> 6
            zero = (value == 0.0) & (mi == 0.0)
            nm = 0.0 if zero else as_float(bits - (b << 58))  # value * 2**(-64 b), exactly
            ne = np.int64(ZERO_EXP) if zero else ei + (b << 6)
            slow = ((is_target | is_obstacle) & beyond(d)) | ~(
                zero | ((b >= -1) & (b <= 1)))
            om_run[c] = nm
            oe_run[c] = ne
            slow_at[c] = np.uint8(slow)
            any_slow = any_slow | slow
            ei0 = ei_run[c]  # the statistics of a fast neuron (a slow one's come below)
            fast = not slow
            differ = (nm != mi) | (ne != ei0)
            pos_new = nm > 0.0
            pos_old = mi > 0.0
            born = differ & pos_new & (not pos_old) & fast
            new_positive += np.int64(born)
            front = max(front, np.int64(ne) if born else np.int64(ZERO_EXP))
            # x_new / x_old = nm 2**ne / (mi 2**ei0) = value / mi exactly (ei0 = ei where mi is
            # not 0; where it is, inf or nan: never quiet, never both positive)
            ratio = value / mi
            both = differ & pos_new & pos_old & fast
            rbits = as_bits(ratio)
            ihi_max = max(ihi_max, rbits if both else np.int64(0))
            ilo_min = min(ilo_min, rbits if both else np.int64(0x7FF0000000000000))
            quiet = (skip_tol > 0.0) & (ratio > 0.0) & (lo <= ratio) & (ratio <= hi)
            hit = differ & (not quiet) & fast
            hit_at[c] = np.uint8(hit)
            seg_moved += np.int64(hit)
        if any_slow:  # the general rule, neuron by neuron (it reads only the old state)
            for c in range(length):
                if slow_at[c] == 0:
                    continue
                i = i0 + c
                iy, ix = i // wp - pad, i % wp - pad
                mi, ei = mi_run[c], ei_run[c]
                nm, ne = general_rule(m, e, pad, k, iy, ix, dxs, dys, k2s, ws, ois, ns, free,
                                      c == target_c, obst[c] != 0, decay, gain, E, e_block)
                omk[i] = nm
                oek[i] = ne
                differ = nm != mi or ne != ei
                if differ and nm > 0.0 and not mi > 0.0:
                    new_positive += 1
                    front = max(front, np.int64(ne))
                same_sign = (nm > 0.0 and mi > 0.0) or (nm < 0.0 and mi < 0.0)
                dd = ne - ei
                q = nm / mi if same_sign else 0.0
                ratio = q if dd == 0 else (q * TWO64 if dd == 64 else (
                    q * INV64 if dd == -64 else (math.inf if dd > 0 else 0.0)))
                if differ and nm > 0.0 and mi > 0.0:
                    rmax = max(rmax, ratio)
                    rmin = min(rmin, ratio)
                quiet = skip_tol > 0.0 and same_sign and lo <= ratio <= hi
                hit = differ and not quiet
                hit_at[c] = np.uint8(hit)
                seg_moved += 1 if hit else 0
        if seg_moved:  # the box of the neurons that moved, row by row
            moved += seg_moved
            for r in range(ry0, ry1):
                c0 = (r + pad) * wp + x0 + pad - i0
                first = -1
                for c in range(x1 - x0):
                    if hit_at[c0 + c] != 0:
                        first = c
                        break
                if first < 0:
                    continue
                last = first
                for c in range(x1 - x0 - 1, first, -1):
                    if hit_at[c0 + c] != 0:
                        last = c
                        break
                my0, my1 = min(my0, r), max(my1, r + 1)
                mx0, mx1 = min(mx0, x0 + first), max(mx1, x0 + last + 1)
    if ihi_max > 0:
        rmax = max(rmax, as_float(ihi_max))
    rmin = min(rmin, as_float(ilo_min))
    stats[k, 0], stats[k, 1] = rmax, rmin
    stats[k, 2], stats[k, 3] = new_positive, moved
    stats[k, 4], stats[k, 5], stats[k, 6], stats[k, 7] = my0, my1, mx0, mx1
    stats[k, 8] = front


@numba.njit(inline='always', **J)
def flat(m, e, free, obstacles):
    """Return the padded planes flattened, the booleans as bytes (bitwise, vectorized)."""
    n_theta, hp, wp = m.shape
    return (m.reshape((n_theta, hp * wp)), e.reshape((n_theta, hp * wp)),
            free.reshape((free.shape[0], hp * wp)).view(np.uint8),
            obstacles.reshape(hp * wp).view(np.uint8))


@numba.njit(inline='always', **J)
def scratch_size(y0, y1, x0, x1, pad, wp):
    """Return the length of a plane's scratch: the box's one run, or one row of it."""
    full = x0 == 0 and x1 == wp - 2 * pad
    return max((y1 - y0) * wp if full else x1 - x0, 0)


@numba.njit(**LEAN)
def finish(m, e, pad, y0, y1, x0, x1, ratios, counts, out_m, out_e, stats, copy):
    """Write the planes' results into the state (unless ``copy`` is False); reduce the stats."""
    n_theta, hp, wp = m.shape
    mf = m.reshape((n_theta, hp * wp))
    ef = e.reshape((n_theta, hp * wp))
    for k in range(n_theta if copy else 0):
        for iy in range(y0, y1):
            i0 = (iy + pad) * wp + x0 + pad
            # through slices: mf[k, i] had been a gather and a scatter (negative indices)
            m_row, e_row = mf[k, i0:i0 + x1 - x0], ef[k, i0:i0 + x1 - x0]
            om_row, oe_row = out_m[k, i0:i0 + x1 - x0], out_e[k, i0:i0 + x1 - x0]
            for c in range(x1 - x0):
                m_row[c] = om_row[c]
                e_row[c] = oe_row[c]
    rmax, rmin = -1.0, math.inf
    new_positive, moved = 0, 0
    front = ZERO_EXP
    my0, my1, mx0, mx1 = y1, y0, x1, x0
    for k in range(n_theta):
        front = max(front, int(stats[k, 8]))
        rmax = max(rmax, stats[k, 0])
        rmin = min(rmin, stats[k, 1])
        new_positive += int(stats[k, 2])
        moved += int(stats[k, 3])
        my0, my1 = min(my0, int(stats[k, 4])), max(my1, int(stats[k, 5]))
        mx0, mx1 = min(mx0, int(stats[k, 6])), max(mx1, int(stats[k, 7]))
    ratios[0], ratios[1] = rmax, rmin
    counts[0], counts[1] = new_positive, moved
    counts[2], counts[3], counts[4], counts[5] = my0, my1, mx0, mx1
    counts[6] = front


@numba.njit(**LEAN)
def update_serial(m, e, pad, y0, y1, x0, x1, dxs, dys, k2s, ws, ois, nslots, free, obstacles,
                  target_k, tx, ty, decay, gain, E, skip_tol, lo, hi, e_front, ratios, counts,
                  out_m, out_e, stats, lateral, eref, slow_at, hit_at, copy):
    """
    One update, the heading planes in turn (see the module's docstring).

    ``lateral``, ``eref``, ``slow_at`` and ``hit_at`` are the planes' scratch, of at least
    :func:`scratch_size` (a padded plane's size always is). With ``copy`` False the new planes
    stay in ``out_m``, ``out_e`` (a full update: the caller swaps the buffers; their padding is
    the state's, zero).
    """
    mf, ef, ff, of = flat(m, e, free, obstacles)
    for k in range(m.shape[0]):
        plane(m, e, mf, ef, ff, of, pad, k, y0, y1, x0, x1, dxs, dys, k2s, ws, ois, nslots,
              free, target_k, tx, ty, decay, gain, E, skip_tol, lo, hi, e_front, out_m, out_e,
              stats, lateral, eref, slow_at, hit_at)
    finish(m, e, pad, y0, y1, x0, x1, ratios, counts, out_m, out_e, stats, copy)


@numba.njit(parallel=True, **J)
def update_parallel(m, e, pad, y0, y1, x0, x1, dxs, dys, k2s, ws, ois, nslots, free,
                    obstacles, target_k, tx, ty, decay, gain, E, skip_tol, lo, hi, e_front,
                    ratios, counts, out_m, out_e, stats, lateral, eref, slow_at, hit_at, copy):
    """
    One update, the heading planes on numba's threads; the same results as update_serial.

    Each plane takes scratch of its own (the arguments' scratch is the serial kernel's).
    """
    mf, ef, ff, of = flat(m, e, free, obstacles)
    size = scratch_size(y0, y1, x0, x1, pad, m.shape[2])
    for k in prange(m.shape[0]):
        plane(m, e, mf, ef, ff, of, pad, k, y0, y1, x0, x1, dxs, dys, k2s, ws, ois, nslots,
              free, target_k, tx, ty, decay, gain, E, skip_tol, lo, hi, e_front, out_m, out_e,
              stats, np.empty(size), np.empty(size, dtype=np.int64),
              np.empty(size, dtype=np.uint8), np.empty(size, dtype=np.uint8))
    finish(m, e, pad, y0, y1, x0, x1, ratios, counts, out_m, out_e, stats, copy)


@numba.njit(**J)
def grow_reach(reach, scratch, pad, y0, y1, x0, x1, dxs, dys, k2s, ois, nslots, free,
               obstacles, box):
    """
    Grow ``reach`` by one hop over the cells [y0:y1, x0:x1]; return how many neurons joined.

    As ``NeuralField._grow_reach``: a free neuron joins when a neighbour over a connected motion
    is in the reach; obstacle cells never do. Only neighbours of the neurons that joined in the
    last growth can join now, so the caller passes their box grown by one motion: the result
    is the whole grid's. ``scratch`` (the shape of ``reach``) takes the new values first, so
    that every plane reads the old reach (one hop, as the activity spreads); ``box`` gets the
    cells that joined (y0, y1, x0, x1). All arrays are padded; the padding stays False. The
    booleans are read as bytes (bitwise, vectorized).
    """
    n_theta, hp, wp = reach.shape
    rf = reach.reshape((n_theta, hp * wp)).view(np.uint8)
    sf = scratch.reshape((n_theta, hp * wp)).view(np.uint8)
    ff = free.reshape((free.shape[0], hp * wp)).view(np.uint8)
    ob = obstacles.reshape(hp * wp).view(np.uint8)
    full = x0 == 0 and x1 == wp - 2 * pad
    n_seg = 1 if full else y1 - y0
    joined = 0
    by0, by1, bx0, bx1 = y1, y0, x1, x0
    for k in range(n_theta):
        for g in range(n_seg):
            ry0 = y0 if full else y0 + g  # rows of this run
            ry1 = y1 if full else ry0 + 1
            i0 = (ry0 + pad) * wp + x0 + pad
            length = (ry1 - 1 + pad) * wp + x1 + pad - i0
            own = rf[k, i0:i0 + length]
            out = sf[k, i0:i0 + length]
            for c in range(length):
                out[c] = own[c]
            for s in range(nslots[k]):
                j0 = i0 + dys[k, s] * wp + dxs[k, s]
                src = rf[k2s[k, s], j0:j0 + length]
                fr = ff[ois[k, s], i0:i0 + length]
                for c in range(length):
                    out[c] |= src[c] & fr[c]
            count = 0
            obr = ob[i0:i0 + length]  # not ob[i0 + c]: negative indices
            for c in range(length):
                value = out[c] & (obr[c] ^ np.uint8(1))
                out[c] = value
                count += np.int64(value != own[c])
            if count:
                joined += count
                for c in range(length):
                    if out[c] != own[c]:
                        iy, ix = (i0 + c) // wp - pad, (i0 + c) % wp - pad
                        by0, by1 = min(by0, iy), max(by1, iy + 1)
                        bx0, bx1 = min(bx0, ix), max(bx1, ix + 1)
    for k in range(n_theta):  # every plane has read the old reach: write the new one
        for iy in range(y0, y1):
            i0 = (iy + pad) * wp + x0 + pad
            r_row, s_row = rf[k, i0:i0 + x1 - x0], sf[k, i0:i0 + x1 - x0]
            for c in range(x1 - x0):
                r_row[c] = s_row[c]
    box[0], box[1], box[2], box[3] = by0, by1, bx0, bx1
    return joined


@numba.njit(inline='always', **J)
def pow2(d):
    """Return ``2**d`` exactly for an integer ``d`` <= 1023 (0 below the normal range)."""
    return 0.0 if d < -1022 else as_float((d + BIAS) << 52)


@numba.njit(**J)
def sweep(m, e, pad, sy, sx, dxs, dys, k2s, ws, ois, nslots, free, obstacles, target_k, tx, ty,
          decay, gain, E, e_block, result):
    """
    One Gauss-Seidel sweep of every neuron, in place, rows and columns in the order ``sy, sx``.

    The cold start's rule (docs/planner.md, decision 23): each neuron gets eqn (6)'s update from
    its neighbours as they are now, this sweep's included, so that activity crosses the grid
    along the sweep's direction in one sweep (cell by cell, every heading of a cell in turn).
    Each term is scaled relative to the largest block among the neuron's terms, as in the
    general rule, by a power of two built from its bits (a term more than 1022 binary orders
    below it is dropped). ``result`` gets the largest and the smallest ratio new/old over the
    neurons positive before and after, and the count of new positives (as floats).
    """
    n_theta, hp, wp = m.shape
    ny, nx = hp - 2 * pad, wp - 2 * pad
    plane_size = hp * wp
    mf = m.reshape(n_theta * plane_size)
    ef = e.reshape(n_theta * plane_size)
    ff = free.reshape(free.shape[0] * plane_size).view(np.uint8)
    of = obstacles.reshape(plane_size).view(np.uint8)
    width = dxs.shape[1]
    step = np.empty((n_theta, width), dtype=np.int64)  # flat offset of each motion's neighbour
    gate = np.empty((n_theta, width), dtype=np.int64)  # flat offset of its free plane
    for k in range(n_theta):
        for s in range(nslots[k]):
            step[k, s] = (k2s[k, s] - k) * plane_size + dys[k, s] * wp + dxs[k, s]
            gate[k, s] = ois[k, s] * plane_size - k * plane_size
    rmax, rmin, new_positive = 0.0, math.inf, 0
    for qy in range(ny):
        iy = qy if sy > 0 else ny - 1 - qy
        for qx in range(nx):
            ix = qx if sx > 0 else nx - 1 - qx
            cell = (iy + pad) * wp + ix + pad
            is_obstacle = of[cell] != 0
            at_target = iy == ty and ix == tx
            for k in range(n_theta):
                i = k * plane_size + cell
                ns = nslots[k]
                mi = mf[i]
                ei = np.int64(ef[i])
                is_target = at_target and (target_k == -1 or target_k == k)
                total = 0.0
                ref = ei
                fast = mi != 0.0 and decay > 0.0
                if fast:  # relative to its own block: one pass (every term within the window)
                    for s in range(ns):
                        j = i + step[k, s]
                        mj = mf[j]
                        if ff[i + gate[k, s]] != 0 and mj > 0.0:
                            d = np.int64(ef[j]) - ei
                            fast = fast and not beyond(d)
                            total += (ws[k, s] * mj) * pow2(d)
                    if (is_target or is_obstacle) and e_block > ref:
                        fast = False
                if not fast:  # relative to the largest block among the terms
                    ref = ei if (mi != 0.0 and decay > 0.0) else np.int64(ZERO_EXP)
                    if (is_target or is_obstacle) and e_block > ref:
                        ref = np.int64(e_block)
                    for s in range(ns):
                        j = i + step[k, s]
                        if ff[i + gate[k, s]] != 0 and mf[j] > 0.0 and ef[j] > ref:
                            ref = np.int64(ef[j])
                    if ref == ZERO_EXP:
                        continue  # no input and no activity: it stays at zero
                    total = 0.0
                    for s in range(ns):
                        j = i + step[k, s]
                        mj = mf[j]
                        if ff[i + gate[k, s]] != 0 and mj > 0.0:
                            total += (ws[k, s] * mj) * pow2(np.int64(ef[j]) - ref)
                if is_target:
                    total += E * pow2(-ref)  # ref >= e_block: within range
                if is_obstacle:
                    total -= E * pow2(-ref)
                value = gain * total
                if decay > 0.0 and mi != 0.0:
                    value += decay * mi * pow2(ei - ref)
                if value == 0.0:
                    nm, ne = 0.0, np.int64(ZERO_EXP)
                else:
                    biased = (as_bits(value) >> 52) & 0x7FF
                    if biased == 0:  # subnormal: the general form
                        nm, fe = math.frexp(value)
                        b = 64 * ((fe - 1) // 64)
                        nm = math.ldexp(value, -b)
                    else:
                        b = 64 * ((biased - 1023) // 64)  # 2**(fe - 1) <= |value|
                        nm = value * pow2(-b)
                    ne = ref + b
                if nm > 0.0:
                    if mi > 0.0:
                        ratio = nm / mi
                        if ne != ei:
                            ratio *= pow2(min(ne - ei, 1023))
                        rmax = max(rmax, ratio)
                        rmin = min(rmin, ratio)
                    else:
                        new_positive += 1
                mf[i] = nm
                ef[i] = ne
    result[0], result[1], result[2] = rmax, rmin, new_positive
