"""A plain Dijkstra over the planner motion lattice, for the tests only (the planner has none)."""

import heapq
import math


def shortest_path_length(field, start, *, max_nodes=5_000_000):
    """
    Return the shortest xy length [m] from neuron ``start`` to any target neuron of ``field``.

    Edges are the lattice motions between free neurons (what the ascent may take), weighted by
    the distance between cell centres; returns ``math.inf`` when no target is reachable.
    """
    res = field.geometry.resolution
    obstacles = field.obstacles
    best = {start: 0.0}
    queue = [(0.0, start)]
    done = set()
    while queue:
        cost, node = heapq.heappop(queue)
        if node in done:
            continue
        if field.at_target(node):
            return cost
        done.add(node)
        if len(done) > max_nodes:
            raise RuntimeError('lattice too large for the test Dijkstra')
        k, iy, ix = node
        for _, nxt in field.neighbours(node):
            if obstacles[nxt[1], nxt[2]]:
                continue
            step = res * math.hypot(nxt[2] - ix, nxt[1] - iy)
            new = cost + step
            if new < best.get(nxt, math.inf):
                best[nxt] = new
                heapq.heappush(queue, (new, nxt))
    return math.inf
