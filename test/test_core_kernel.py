"""The update kernels: extended exponent (numba and numpy twins), log-sum-exp, plain."""

import math

from neurodyn_nav.core import kernel
from neurodyn_nav.core.field import FieldParams, NeuralField
from neurodyn_nav.core.world import GridGeometry
import numpy as np
import pytest


def test_numba_is_installed():
    """The numba kernel is the default: numba is a dependency (requirements.txt, package.xml)."""
    assert kernel.numba_available()


def test_numba_kernel_compiles():
    """The compiled kernel is there (a kernel that fails to compile must not go unnoticed)."""
    assert kernel.numba_kernel(wait=True) is not None, kernel.numba_error()
    from neurodyn_nav.core import kernel_numba
    # the serial kernel runs without numba's reference counting on this numba (decision 19)
    assert kernel_numba.LEAN.get('_nrt') is False
    assert kernel_numba.update_serial.targetoptions.get('_nrt') is False


def test_parallel_kernel_gives_the_serial_results_bit_for_bit():
    """kernel_threads 0 runs the planes on numba's threads: the same bits as one thread."""
    assert kernel.parallel_ready(wait=True)
    geometry = GridGeometry(60, 40, 1.0, 0.0, 0.0)  # 57 600 neurons: above PARALLEL_NEURONS
    assert 24 * 60 * 40 >= kernel.PARALLEL_NEURONS
    walls = np.zeros((40, 60), dtype=bool)
    walls[5:30, 20] = walls[20, 30:55] = True
    fields = [NeuralField(geometry, FieldParams(kernel='numba', kernel_threads=threads,
                                                skip_tol=0.0), obstacles=walls)
              for threads in (1, 0)]
    for step in range(70):
        for field in fields:
            if step == 0:
                field.set_target(50.0, 35.0, 0.0)
            if step == 35:
                field.set_obstacles(np.zeros((40, 60), dtype=bool))
            field.update()
        serial, parallel = fields
        assert np.array_equal(serial._state, parallel._state)
        assert np.array_equal(serial._exponent, parallel._exponent)
        assert serial.last_delta == parallel.last_delta
        assert serial.last_new_positive == parallel.last_new_positive
        assert serial._dirty == parallel._dirty


def _fields(geometry, walls, kernels, **kwargs):
    fields = {name: NeuralField(geometry, FieldParams(kernel=name, **kwargs), obstacles=walls)
              for name in kernels}
    fields['plain'] = NeuralField(geometry, FieldParams(log_domain=False, **kwargs),
                                  obstacles=walls)
    return fields


@pytest.mark.parametrize('dt, E', [(0.05, 100.0), (1.0, 100.0), (1.0, 0.5)])
def test_kernels_agree_while_the_world_changes(dt, E):
    """
    All the forms of the update agree while the target moves and a wall goes (E below 1 too).

    An input below 1 has its own exponent block (-64): it enters with its value, not scaled by
    its block twice (found in review: E = 0.5 had given the plain landscape times 2**-64).
    """
    kernels = ['numpy', 'logsumexp'] + (['numba'] if kernel.numba_available() else [])
    geometry = GridGeometry(30, 20, 1.0, 0.0, 0.0)
    walls = np.zeros((20, 30), dtype=bool)
    walls[5:15, 12] = True
    walls[3, 3] = walls[4, 4] = True  # two cells touching at a corner
    fields = _fields(geometry, walls, kernels, dt=dt, E=E, skip_tol=0.0)  # no skipping: bitwise
    for field in fields.values():
        field.set_target(25.0, 10.0, 0.0)
    for step in range(80):
        if step == 40:  # the world changes: the target moves, the wall goes
            for field in fields.values():
                field.set_target(2.0, 2.0)
                field.set_obstacles(np.zeros((20, 30), dtype=bool))
        for field in fields.values():
            field.update()
        plain = fields['plain'].activity()
        ext = fields['numpy'].activity()
        # the extended exponent computes what the plain form computes, scaled by powers of two
        assert np.array_equal(ext, plain)
        if 'numba' in fields:  # the numba kernel and its numpy twin: identical in every bit
            assert np.array_equal(fields['numba']._state, fields['numpy']._state)
            assert np.array_equal(fields['numba']._exponent, fields['numpy']._exponent)
            assert fields['numba'].last_delta == fields['numpy'].last_delta
            assert fields['numba']._dirty == fields['numpy']._dirty
            # the reach, grown by the compiled rule and by numpy
            assert np.array_equal(fields['numba']._reach, fields['numpy']._reach)
            assert fields['numba']._reach_growing == fields['numpy']._reach_growing
        log = fields['logsumexp'].activity()
        both = plain != 0
        np.testing.assert_allclose(ext[both], log[both], rtol=1e-9)
        assert fields['numpy'].settled == fields['logsumexp'].settled


@pytest.mark.parametrize('name', ['numpy', 'numba'])
def test_extended_exponent_never_underflows_on_a_700_hop_corridor(name):
    geometry = GridGeometry(702, 3, 1.0, 0.0, 0.0)
    walls = np.ones((3, 702), dtype=bool)
    walls[1, 1:701] = False
    field = NeuralField(geometry, FieldParams(kernel=name), obstacles=walls)
    log = NeuralField(geometry, FieldParams(kernel='logsumexp'), obstacles=walls)
    for f in (field, log):
        f.set_target(700.5, 1.5, 0.0)
        f.update(720)
    a, b = field.log_activity(), log.log_activity()
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    assert a[0, 1, 2] < -1000  # far below ln(smallest float64 subnormal), -745
    finite = np.isfinite(a)
    assert np.all(np.abs(a[finite] - b[finite]) <= 1e-9 * np.abs(b[finite]) + 1e-9)
    assert field.next_location((0, 1, 2)) == (0, 1, 3)


@pytest.mark.parametrize('hint', ['kept', 'off', 'far'])
def test_the_front_hint_never_changes_a_bit(hint):
    """
    A neuron at zero takes its terms relative to the front's block, a hint (decision 19).

    Along a serpentine of about 300 hops (the front crosses more than a dozen exponent blocks),
    with the hint the kernel keeps, with one always three blocks above the front (within the
    window: the fast path from another block) and with one eight blocks above (beyond the
    window: the neurons of the front take the general rule), the numba kernel gives the numpy
    twin's bits at every update.
    """
    assert kernel.numba_kernel(wait=True) is not None, kernel.numba_error()
    geometry = GridGeometry(50, 32, 1.0, 0.0, 0.0)
    walls = np.zeros((32, 50), dtype=bool)
    for index, row in enumerate(range(3, 32, 6)):  # the gaps at alternate ends
        walls[row, :47] = walls[row, 3:] = True
        walls[row, 47:] = index % 2 == 1
        walls[row, :3] = index % 2 == 0
    fields = {name: NeuralField(geometry, FieldParams(kernel=name), obstacles=walls)
              for name in ('numba', 'numpy')}
    for field in fields.values():
        field.set_target(1.5, 1.5)
    blocks = {0}
    for step in range(340):
        if hint != 'kept':
            above = 3 if hint == 'off' else 8
            fields['numba']._kernel_spec()['e_front'] = min(blocks) + above * 64
        for field in fields.values():
            field.update()
        numba, twin = fields['numba'], fields['numpy']
        assert np.array_equal(numba._state, twin._state), step
        assert np.array_equal(numba._exponent, twin._exponent), step
        assert numba.last_delta == twin.last_delta and numba._dirty == twin._dirty, step
        blocks.update(np.unique(numba._exponent[numba._state > 0]).tolist())
    assert len(blocks) >= 12, sorted(blocks)
    assert np.isfinite(fields['numba'].log_activity()[:, 30, 1]).any()  # the far end


def test_neighbours_at_the_edge_of_the_window_give_the_twins_bits():
    """
    Neighbours 384 to 4096 binary orders apart: the fast path up to the window, then the rule.

    Each row of the landscape falls by a fixed number of binary orders per cell (one row per
    step, on both sides of ``WINDOW``); the numba kernel and the numpy twin agree in every bit
    over several updates, and no activity is lost (finite wherever it was).
    """
    from neurodyn_nav.core import kernel_numba
    assert kernel.numba_kernel(wait=True) is not None, kernel.numba_error()
    window = kernel_numba.WINDOW
    steps = [384, window - 64, window, window + 64, 960, 1024, 4096]
    geometry = GridGeometry(8, len(steps), 1.0, 0.0, 0.0)
    ix = np.arange(8)[None, None, :]
    orders = np.array(steps, dtype=float)[None, :, None] * ix
    log_x = np.broadcast_to(-orders * math.log(2.0), (24, len(steps), 8)).copy()
    fields = {name: NeuralField(geometry, FieldParams(kernel=name)) for name in ('numba', 'numpy')}
    for field in fields.values():
        field.set_target(0.5, 0.5)
        field.set_log_activity(log_x)
    for step in range(4):
        for field in fields.values():
            field.touch()
            field.update()
        numba, twin = fields['numba'], fields['numpy']
        assert np.array_equal(numba._state, twin._state), step
        assert np.array_equal(numba._exponent, twin._exponent), step
        assert numba.last_delta == twin.last_delta, step
    assert np.isfinite(fields['numba'].log_activity()).all()


@pytest.mark.parametrize('name', ['numpy', 'logsumexp', 'numba'])
def test_work_skipping_is_exact_with_skip_tol_0(name):
    geometry = GridGeometry(40, 30, 1.0, 0.0, 0.0)
    walls = np.zeros((30, 40), dtype=bool)
    walls[10:20, 15:17] = True
    skipping = NeuralField(geometry, FieldParams(kernel=name, skip_tol=0.0), obstacles=walls)
    full = NeuralField(geometry, FieldParams(kernel=name, skip_tol=0.0), obstacles=walls)
    for field in (skipping, full):
        field.set_target(35.0, 15.0)
    for step in range(150):
        if step == 60:
            for field in (skipping, full):
                field.set_obstacles(np.zeros((30, 40), dtype=bool))
        full.touch()  # every neuron recomputed every update
        full.update()
        skipping.update()
        assert np.array_equal(skipping.log_activity(), full.log_activity()), step
    assert skipping.settled


def test_kernel_parameter_is_validated():
    with pytest.raises(ValueError, match='kernel'):
        FieldParams(kernel='fortran').validate()
    if not kernel.numba_available():
        with pytest.raises(ValueError, match='numba'):
            FieldParams(kernel='numba').validate()


def test_set_log_activity_far_beyond_float64():
    geometry = GridGeometry(6, 4, 1.0, 0.0, 0.0)
    log_x = np.full((24, 4, 6), -3000.0)
    log_x[0, 1, 1] = math.log(5.0)
    for name in ('numpy', 'logsumexp'):
        field = NeuralField(geometry, FieldParams(kernel=name))
        field.set_log_activity(log_x)
        np.testing.assert_allclose(field.log_activity(), log_x, rtol=1e-12)
