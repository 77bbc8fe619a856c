"""
The lattice optimum: a plain Dijkstra over the field's own connections (a reference only).

The planner never uses it. The tests and the closed-loop suite compare planned paths with it:
the edges are exactly the motions :meth:`NeuralField.neighbours` yields (the same corner masks,
decision 9), between free neurons, weighted by the distance between cell centres.
"""

import heapq
import math

from neurodyn_nav.core.lattice import MOTION_NAMES

#: Slots of the backward motions (``backward``, ``backward-left``, ``backward-right``).
BACKWARD_SLOTS = frozenset(i for i, name in enumerate(MOTION_NAMES) if name.startswith('back'))


def shortest_path(field, start, *, forward_only=False, max_nodes=5_000_000):
    """
    Return ``(length [m], neurons)`` of a shortest lattice path from ``start`` to the target.

    ``forward_only`` drops the backward motions. Returns ``(math.inf, [])`` when no target
    neuron is reachable; raises RuntimeError past ``max_nodes`` settled neurons.
    """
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
            new = cost + res * math.hypot(nxt[2] - ix, nxt[1] - iy)
            if new < best.get(nxt, math.inf):
                best[nxt] = new
                parent[nxt] = node
                heapq.heappush(queue, (new, nxt))
    return math.inf, []


def shortest_path_length(field, start, **kwargs):
    """Return the length [m] of a shortest lattice path from ``start`` (``math.inf``: none)."""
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
