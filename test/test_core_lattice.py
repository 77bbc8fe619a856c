"""The motion lattice: at most six legal motions, symmetric weights, mirror symmetry."""

import math

from neurodyn_nav.core.lattice import build_lattice
import numpy as np
import pytest


def test_at_most_six_neighbours_with_paper_weights():
    lattice = build_lattice(24)
    assert lattice.offsets.shape == (24, 6, 3)
    assert np.all(np.abs(lattice.offsets[:, :, :2]) <= 1)
    # forward/backward straight keep the heading, turns change it by exactly one bin
    assert np.array_equal(lattice.offsets[:, :, 2], np.tile([0, 1, -1, 0, -1, 1], (24, 1)))
    # w = mu/d for 0 < d < r0 = 2: every motion of the default lattice is connected
    assert np.all(lattice.distances > 0) and np.all(lattice.distances < 2.0)
    np.testing.assert_allclose(lattice.weights, 1.0 / lattice.distances)
    # heading 0 (east): straight ahead is one cell east, straight back one cell west
    assert lattice.offsets[0, 0].tolist() == [1, 0, 0]
    assert lattice.offsets[0, 3].tolist() == [-1, 0, 0]
    # heading 6 (north, REP 103): straight ahead is one cell north
    assert lattice.offsets[6, 0].tolist() == [0, 1, 0]


@pytest.mark.parametrize('n_theta', [8, 16, 24, 36])
def test_neighbour_relation_and_weights_are_symmetric(n_theta):
    lattice = build_lattice(n_theta)
    edges = {}
    for k in range(n_theta):
        for _, dx, dy, k2, w in lattice.motions(k):
            edges[(k, dx, dy, k2)] = w
    for (k, dx, dy, k2), w in edges.items():
        assert edges[(k2, -dx, -dy, k)] == pytest.approx(w)  # w_ij = w_ji


def test_mirror_headings_get_mirror_offsets():
    lattice = build_lattice(24)
    for k in range(24):
        mirror = (12 - k) % 24  # reflection x -> -x maps heading theta to pi - theta
        straight = lattice.offsets[k, 0]
        assert lattice.offsets[mirror, 0].tolist() == [-straight[0], straight[1], 0]


def test_k_max_turns_one_bin_per_step_and_bad_parameters_are_refused():
    lattice = build_lattice(24, step_cells=2.0)
    assert lattice.k_max == pytest.approx((2 * math.pi / 24) / 2.0)
    assert lattice.pad == 2
    with pytest.raises(ValueError, match='n_theta'):
        build_lattice(3)
    with pytest.raises(ValueError, match='r0'):
        build_lattice(24, r0=float('nan'))
    # with r0 <= 1 no motion is connected at all
    assert not build_lattice(24, r0=1.0).weights.any()
