"""
The lattice optimum: a plain Dijkstra over the field's own connections (a reference only).

The planner never uses it. The tests and the closed-loop suite compare planned paths with it:
the edges are exactly the motions :meth:`NeuralField.neighbours` yields (the same corner masks,
decision 9), between free neurons, weighted by the distance between cell centres; a backward
motion's length counts :func:`reverse_factor` times, the field's own reverse preference
(decision 18; 1 with ``reverse_penalty: 1``).
"""

import heapq
import math

from neurodyn_nav.core.lattice import MOTION_NAMES

#: Slots of the backward motions (``backward``, ``backward-left``, ``backward-right``).
BACKWARD_SLOTS = frozenset(i for i, name in enumerate(MOTION_NAMES) if name.startswith('back'))


def reverse_factor(params):
    """
    Return how many times a backward motion's length counts, as the field weighs it.

    The steady state is a soft-min over walks with cost ``ln(A d / (mu rho))`` per hop, so a
    one-cell backward hop costs ``ln(A reverse_penalty / mu) / ln(A / mu)`` forward hops (2 with
    the defaults A = 10, mu = 1, reverse_penalty = 10); 1 with ``reverse_penalty`` 1.
    """
    if params.reverse_penalty <= 1.0:
        return 1.0
    base = math.log(params.A / params.mu)
    if base <= 0.0:
        return float(params.reverse_penalty)
    return math.log(params.A * params.reverse_penalty / params.mu) / base


def shortest_path(field, start, *, forward_only=False, reverse_factor=None,
                  max_nodes=5_000_000):
    """
    Return ``(cost [m], neurons)`` of a cheapest lattice path from ``start`` to the target.

    The cost is the xy length with backward motions counted ``reverse_factor`` times (None: as
    the field weighs them, :func:`reverse_factor`; 1.0: plain length). ``forward_only`` drops
    the backward motions. Returns ``(math.inf, [])`` when no target neuron is reachable; raises
    RuntimeError past ``max_nodes`` settled neurons.
    """
    factor = _reverse_factor(field.params) if reverse_factor is None else float(reverse_factor)
    res = field.geometry.resolution
    obstacles = field.obstacles
    start = tuple(int(v) for v in start)
    best = {start: 0.0}
    parent = {start: None}
    queue = [(0.0, start)]
    done = set()
    while queue:
        cost, node = heapq.heappop(queue)
        if node in done:
            continue
        if field.at_target(node):
            path = [node]
            while parent[path[-1]] is not None:
                path.append(parent[path[-1]])
            return cost, path[::-1]
        done.add(node)
        if len(done) > max_nodes:
            raise RuntimeError('lattice too large for the reference Dijkstra')
        k, iy, ix = node
        for slot, nxt in field.neighbours(node):
            if obstacles[nxt[1], nxt[2]] or (forward_only and slot in BACKWARD_SLOTS):
                continue
            step = res * math.hypot(nxt[2] - ix, nxt[1] - iy)
            new = cost + (factor * step if slot in BACKWARD_SLOTS else step)
            if new < best.get(nxt, math.inf):
                best[nxt] = new
                parent[nxt] = node
                heapq.heappush(queue, (new, nxt))
    return math.inf, []


_reverse_factor = reverse_factor


def shortest_path_length(field, start, **kwargs):
    """Return the cost [m] of a cheapest lattice path from ``start`` (``math.inf``: none)."""
    return shortest_path(field, start, **kwargs)[0]


def reverse_share(field, neurons):
    """
    Return the share (0..1) of the xy length of a neuron path driven by backward motions.

    Steps that are not lattice motions (a re-synchronised present location) are left out.
    """
    total = backward = 0.0
    lattice = field.lattice
    for a, b in zip(neurons, neurons[1:]):
        k, iy, ix = (int(v) for v in a)
        k2, jy, jx = (int(v) for v in b)
        for slot in range(6):
            dx, dy, dk = (int(v) for v in lattice.offsets[k, slot])
            if (dx, dy, (k + dk) % lattice.n_theta) == (jx - ix, jy - iy, k2):
                step = math.hypot(dx, dy)
                total += step
                backward += step if slot in BACKWARD_SLOTS else 0.0
                break
    return backward / total if total > 0.0 else 0.0
