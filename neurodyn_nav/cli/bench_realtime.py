"""
The real-time sections of ``neurodyn-nav bench`` (issue 10): cold start, reaction, Nav2 maps.

Cold start and reaction are measured over topics: the planner node runs as its own process with
the packaged parameters (``robot_radius`` 0, so that a one-cell box covers one cell), and a
probe node in this process publishes the map, the goal, the obstacles and a stationary robot's
odometry (100 Hz) and times ``command_pose``. The Nav2 maps are planned in this process with the
core planner, at their own 5 cm cells and at the small car's planning resolution
(config/small_car.yaml), and driven in closed loop (neural tracking) with that car.
"""

import dataclasses
import math
import os
import statistics
import subprocess
import sys
import time

from neurodyn_nav.core.config import load_params, PACKAGED, packaged_params, share_path
from neurodyn_nav.core.field import FieldParams
from neurodyn_nav.core.lattice_optimum import shortest_path_length
from neurodyn_nav.core.planner import Planner, PLANNING, WAITING_FOR_ACTIVITY
from neurodyn_nav.core.runner import run
from neurodyn_nav.core.scenario import load_scenario
from neurodyn_nav.core.world import load_map
import numpy as np

HOUSE = 'house_door_closed'
START = (2.5, 87.5, math.pi)   # the upper-left corner, facing west
GOAL = (87.5, 87.5)            # the upper-right corner: the longest route of the house
NEAR_GOAL = (12.5, 87.5)       # a goal near the robot, between two cold starts


def _percentile(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _house_spread(field_params):
    """Run the house's cold start in this process; return (planner, passes, seconds)."""
    planner = Planner(field_params, robot_radius=0.0, horizon=100000)
    planner.set_map(load_map(share_path(f'config/maps/{HOUSE}.yaml')))
    planner.set_pose(*START)
    for _ in range(10):  # the node's cycles before the goal: the obstacles' input settles
        planner.cycle()
    before = planner.field.iterations
    began = time.perf_counter()
    planner.set_goal(*GOAL)
    planner.spread(math.inf)  # what the node's slices run (spread_threads: decision 20)
    return planner, planner.field.iterations - before, time.perf_counter() - began


def core_cold_start():
    """In this process: passes and time until the activity is at the robot; Dijkstra time."""
    params = packaged_params()
    planner, updates, field_s = _house_spread(params.field)
    _, sync_updates, sync_s = _house_spread(
        dataclasses.replace(params.field, cold_start='synchronous'))
    rollout = planner.field.rollout(planner.present, 100000)
    length = sum(math.dist(planner.field.pose_of(a)[:2], planner.field.pose_of(b)[:2])
                 for a, b in zip(rollout, rollout[1:]))
    began = time.perf_counter()
    optimum = shortest_path_length(planner.field, planner.present)
    dijkstra_s = time.perf_counter() - began
    return {'updates': updates, 'field_s': field_s, 'ms_per_update': 1000.0 * field_s / updates,
            'method': params.field.cold_start, 'synchronous_updates': sync_updates,
            'synchronous_s': sync_s, 'hops': len(rollout) - 1, 'route_m': length,
            'optimum_m': optimum, 'dijkstra_s': dijkstra_s}


def _start_planner(params_files=()):
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    command = [sys.executable, '-m', 'neurodyn_nav.ros.planner_node', '--ros-args',
               '--params-file', str(share_path(PACKAGED))]
    for path in params_files:
        command += ['--params-file', str(path)]
    if not params_files:
        command += ['-p', 'robot_radius:=0.0']
    return subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _stop(process):
    process.terminate()
    try:
        process.wait(10.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def over_topics(*, cold_starts=3, trials=50, occupancy=None, start=None, goal=None,
                params_files=(), wait=3.0, timeout=30.0, settle=3.0):
    """
    Time cold starts and obstacle reactions over topics against planner processes.

    Each cold start is a fresh planner process (no activity left from an earlier goal: with one,
    the robot follows the old landscape while the new front spreads); the reaction trials run
    against the last one. By default the house (START, GOAL, the packaged parameters with
    robot radius 0); else ``occupancy`` (an OccupancyMap), ``start`` (x, y, yaw), ``goal``
    (x, y) and ``params_files`` after the packaged ones; ``wait`` [s] after the process has
    subscribed before the goal (its map taken, its obstacles settled), ``settle`` [s] after
    the last cold start before the reaction trials.
    """
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import OccupancyGrid, Odometry
    from neurodyn_nav.ros import convert
    from neurodyn_nav.ros.convert import LATCHED, RELIABLE

    os.environ.setdefault('ROS_DOMAIN_ID', str(110 + os.getpid() % 90))  # its own graph
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init()
    process = None
    node = rclpy.create_node('bench_probe')
    try:
        map_pub = node.create_publisher(OccupancyGrid, 'map', LATCHED)
        obstacles_pub = node.create_publisher(OccupancyGrid, 'obstacles', LATCHED)
        goal_pub = node.create_publisher(PoseStamped, 'goal_pose', RELIABLE)
        odom_pub = node.create_publisher(Odometry, 'odom', RELIABLE)
        commands = []
        node.create_subscription(PoseStamped, 'command_pose', lambda m: commands.append(
            (time.monotonic(), m.pose.position.x, m.pose.position.y)), RELIABLE)
        if occupancy is None:
            occupancy = load_map(share_path(f'config/maps/{HOUSE}.yaml'))
        start = START if start is None else tuple(start)
        goal_xy = GOAL if goal is None else tuple(goal)
        g = occupancy.geometry
        robot = list(start)

        def stamp():
            return node.get_clock().now().to_msg()

        node.create_timer(0.01, lambda: odom_pub.publish(convert.odom_to_msg(
            *robot, 0.0, 0.0, frame_id='map', child_frame_id='base_link', stamp=stamp())))

        def spin_until(predicate, timeout):
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                if predicate():
                    return True
                rclpy.spin_once(node, timeout_sec=0.002)
            return predicate()

        def spin_for(seconds):
            spin_until(lambda: False, seconds)

        def layer(cells):
            data = np.zeros((g.ny, g.nx), dtype=np.int8)
            for ix, iy in cells:
                data[iy, ix] = 100
            return convert.grid_to_msg(data, g, frame_id='map', stamp=stamp())

        def goal(x, y):
            goal_pub.publish(convert.pose_stamped(x, y, None, frame_id='map', stamp=stamp()))

        map_pub.publish(convert.grid_to_msg(occupancy.data, g, frame_id='map', stamp=stamp()))
        obstacles_pub.publish(layer([]))
        colds = []
        for run_index in range(cold_starts):
            if process is not None:
                _stop(process)
                spin_until(lambda: goal_pub.get_subscription_count() == 0, 10.0)
            process = _start_planner(params_files)
            assert spin_until(lambda: goal_pub.get_subscription_count() > 0 and
                              obstacles_pub.get_subscription_count() > 0, 60.0), 'no planner'
            spin_for(wait)  # the latched map and layer are taken
            sent = time.monotonic()
            goal(*goal_xy)
            if spin_until(lambda: commands and commands[-1][0] > sent, timeout):
                colds.append(commands[-1][0] - sent)
        spin_for(settle)
        latencies = []
        for _ in range(trials):
            baseline = commands[-1][1:3]
            spin_for(np.random.uniform(0.0, 0.05))
            published = time.monotonic()
            obstacles_pub.publish(layer([g.cell_of(*baseline)]))
            if spin_until(lambda: commands[-1][0] > published and
                          tuple(commands[-1][1:3]) != tuple(baseline), 5.0):
                latencies.append(commands[-1][0] - published)
            obstacles_pub.publish(layer([]))
            spin_for(0.5)
            robot[0] = start[0] + 3.0  # away and back: the present location resynchronises
            spin_for(0.3)
            robot[0] = start[0]
            cleared = time.monotonic()
            spin_until(lambda: commands[-1][0] > cleared + 0.1 and
                       tuple(commands[-1][1:3]) == tuple(baseline), 10.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if process is not None:
            _stop(process)
    ms = [1000.0 * t for t in latencies]
    return {'cold_start_s': colds, 'reaction_ms': ms,
            'reaction_median_ms': statistics.median(ms) if ms else None,
            'reaction_p99_ms': _percentile(ms, 0.99) if ms else None,
            'reaction_worst_ms': max(ms) if ms else None, 'trials': trials}


def cold_start_section(core, topics):
    """Return the markdown of the cold start section."""
    colds = topics['cold_start_s']
    lines = [
        '## Cold start: goal to first command', '',
        f'The 90 x 90 x 24 house with door L closed (`{HOUSE}`), robot at {START[:2]} facing '
        f'west, goal {GOAL} (any heading): the longest route of the house, {core["hops"]} '
        f'lattice hops, {core["route_m"]:.1f} m (the lattice optimum {core["optimum_m"]:.1f} m; '
        'no pair of cells in the house is 185 m apart). Over topics: the planner node as a '
        'process with the packaged parameters (20 cycles/s, spreading slices, decision 20 of '
        'docs/planner.md), the goal published by a probe once the process has its map, the '
        'time to the first `command_pose`; each cold start a fresh process (no activity of an '
        'earlier goal), the goal 3 s after the process has subscribed (by then its numba kernel '
        'has loaded from the cache in the background, about 1 s, decision 19, and its cycles '
        "have settled the obstacles' input, decision 20).",
        '',
        '| measure | value |', '|---|---|',
        f'| goal to first command over topics ({len(colds)} runs) | median '
        f'{statistics.median(colds):.3f} s, worst {max(colds):.3f} s |' if colds else
        '| goal to first command over topics | not measured |',
        f'| the same spread in one process, no ROS (cold start `{core["method"]}`, decision 23 '
        f'of docs/planner.md: passes until the activity is at the robot) | '
        f'{core["field_s"]:.3f} s ({core["updates"]} passes, {core["ms_per_update"]:.2f} ms '
        'each) |',
        f'| the same with `cold_start: synchronous` (the paper: one hop per update) | '
        f'{core["synchronous_s"]:.3f} s ({core["synchronous_updates"]} updates) |',
        f'| plain Dijkstra over the same lattice (`core/lattice_optimum.py`, the whole '
        f'route) | {core["dijkstra_s"]:.3f} s |',
        "| the paper's rate (one update per 50 ms cycle) | "
        f'{core["synchronous_updates"] * 0.05:.2f} s |', '',
        'What limits it: with sweeps, the cost of a sweep of the whole grid (every neuron once, '
        'in place) times the sweeps until the activity is at the robot (one when the route '
        "runs in the first sweep's direction, a few more when it turns back); with the "
        'synchronous update, the front crosses one hop per update, so the number of hops '
        "times the cost of one update of the spreading region. The obstacles' input has "
        'settled before the goal (the cycles after the map, decision 20), and over topics the '
        'slices take up to 95 % of the time (`spread_budget`), the node and the probe sharing '
        'the two cores.', '']
    return '\n'.join(lines) + '\n'


def reaction_section(topics):
    """Return the markdown of the reaction section."""
    ms = topics['reaction_ms']
    lines = [
        '## Obstacle reaction over topics', '',
        'The planner node as a process on the house (as above, after its route has settled), '
        'odometry at 100 Hz; a one-cell box published on the commanded cell at a random phase '
        'of the cycle, the time to the first `command_pose` that differs (decision 21: the '
        'callback applies the layer, runs one update and publishes); the box is then removed '
        'and the command comes back.', '',
        '| trials | median | 99th percentile | worst | best |', '|---|---|---|---|---|',
        f'| {len(ms)} of {topics["trials"]} | {topics["reaction_median_ms"]:.1f} ms | '
        f'{topics["reaction_p99_ms"]:.1f} ms | {topics["reaction_worst_ms"]:.1f} ms | '
        f'{min(ms):.1f} ms |' if ms else '| 0 | - | - | - | - |', '',
        'What limits it: the callback runs after the update under way of the steady cycle (one '
        'update each 50 ms, a few ms in a settled landscape), then costs the inflation of the '
        'layer, the corner masks of the changed cells and one update; the long tail (the worst '
        'trials) is the scheduler of a 2-core machine shared with other work (load average '
        f'{os.getloadavg()[0]:.1f} when this ended), not a part of the planner measured here.',
        '']
    return '\n'.join(lines) + '\n'


def plan_to_target(planner, *, max_updates: int = 6000, began: float = None) -> dict:
    """
    Cycle the planner (spreading budget 1 s) until the rollout from the robot ends at the target.

    Returns the seconds and passes to the first ``planning`` status (``first_s``,
    ``first_passes``; None if none) and to the full plan (``full_s``, ``full_passes``), and
    ``reached``. ``began``: the ``time.perf_counter()`` the times count from (default: now).
    """
    field = planner.field
    began = time.perf_counter() if began is None else began
    before = field.iterations
    first_s = first_passes = None
    done = False
    while field.iterations - before < max_updates and not done:
        status = planner.cycle(1, budget=1.0)
        if status.state == PLANNING and first_s is None:
            first_s, first_passes = time.perf_counter() - began, field.iterations - before
        done = status.state == PLANNING and field.at_target(
            field.rollout(planner.present, 100000)[-1])
        if status.state not in (PLANNING, WAITING_FOR_ACTIVITY):
            break
    return {'first_s': first_s, 'first_passes': first_passes,
            'full_s': time.perf_counter() - began, 'full_passes': field.iterations - before,
            'reached': bool(done)}


def _plan_nav2(path, *, planning_resolution, robot_radius, max_updates=6000):
    planner = Planner(FieldParams(), robot_radius=robot_radius, horizon=100000,
                      planning_resolution=planning_resolution)
    began = time.perf_counter()
    planner.set_map(load_map(path))
    load_s = time.perf_counter() - began
    from neurodyn_nav.cli.bench import far_apart
    g = planner.field.geometry
    (sx, sy), (gx, gy) = far_apart(~planner.planning_mask())
    planner.set_goal(*g.center(gx, gy))
    planner.set_pose(*g.center(sx, sy), 0.0)
    field = planner.field
    result = plan_to_target(planner, max_updates=max_updates)
    done, plan_s = result['reached'], result['full_s']
    rollout = field.rollout(planner.present, 100000)
    length = sum(math.dist(field.pose_of(a)[:2], field.pose_of(b)[:2])
                 for a, b in zip(rollout, rollout[1:]))
    return {'cells': f'{g.nx} x {g.ny}', 'resolution': g.resolution,
            'neurons': int(np.prod(field.shape)), 'load_s': load_s, 'plan_s': plan_s,
            'updates': field.iterations, 'hops': len(rollout) - 1, 'path_m': length,
            'reached_goal': bool(done), 'start': g.center(sx, sy), 'goal': g.center(gx, gy)}


def _closed_loop(path, start, goal, profile, tmp):
    scenario = tmp / f'{path.stem}.yaml'
    scenario.write_text(
        f'name: {path.stem}\nmap: {path}\nheadings: 24\n'
        f'start: {{x: {start[0]}, y: {start[1]}, yaw: 0.0}}\n'
        f'goal: {{x: {goal[0]}, y: {goal[1]}}}\n')
    options = dataclasses.replace(profile.run_options, tracking='neural')
    result = run(load_scenario(scenario), field_params=profile.field, options=options,
                 tracking_params=profile.tracking, car_params=profile.car)
    return {'reached': result['reached'], 'collided': result['collided'],
            'recoveries': result['recoveries'], 'driven_m': result['path_length'],
            'time_s': result['time_s'], 'wall_s': result['wall_time_s']}


def bench_nav2(names=('tb3_sandbox', 'smoothers_world', 'depot'), *, native=True):
    """Plan each Nav2 map at 5 cm and at the small car's resolution; drive it in closed loop."""
    import tempfile
    import pathlib
    profile = load_params(share_path('config/small_car.yaml'))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            path = share_path(f'config/maps/nav2/{name}.yaml')
            row = {}
            if native:
                row['native'] = _plan_nav2(path, planning_resolution=0.0,
                                           robot_radius=profile.run_options.robot_radius)
                print(f'{name} native: {row["native"]}', flush=True)
            coarse = _plan_nav2(path, planning_resolution=profile.run_options.planning_resolution,
                                robot_radius=profile.run_options.robot_radius)
            row['coarse'] = coarse
            print(f'{name} coarse: {coarse}', flush=True)
            row['closed_loop'] = _closed_loop(path, coarse['start'], coarse['goal'], profile,
                                              pathlib.Path(tmp))
            print(f'{name} closed loop: {row["closed_loop"]}', flush=True)
            out[name] = row
    return out


def nav2_section(results):
    """Return the markdown of the Nav2 maps section."""
    lines = [
        '## Nav2 maps: time to a full plan, at 5 cm and at the planning resolution', '',
        'The three Nav2 maps of config/maps/nav2 (5 cm cells), robot radius 0.15 m, 24 '
        'headings, start and goal far apart in the largest free region of the planning grid '
        '(`far_apart`). Time to a full plan: from the goal until the rollout from the start '
        'ends at the target, with the spreading budget (`Planner.cycle(1, budget=1.0)`). '
        'Planning resolution: 0.2 m, the small car of config/small_car.yaml (decision 22: '
        'one lattice motion is a feasible arc of the car), the map reduced conservatively after '
        'inflation. Closed loop: `core.runner.run` with neural tracking and that car, from the '
        'same start to the same goal.', '',
        '| map | native cells | native: full plan | planning cells | planning: full plan | '
        'path | closed loop |', '|---|---|---|---|---|---|---|']
    for name, row in results.items():
        n, c, loop = row.get('native'), row['coarse'], row['closed_loop']
        native = '- | -' if n is None else (
            f'{n["cells"]} x 24 ({n["neurons"] / 1e6:.2f} M neurons) | {n["plan_s"]:.2f} s '
            f'({n["updates"]} updates{"" if n["reached_goal"] else ", not reached"})')
        lines.append(
            f'| {name} | {native} | {c["cells"]} x 24 of {c["resolution"]:g} m | '
            f'{c["plan_s"]:.2f} s ({c["updates"]} updates, map load {c["load_s"]:.2f} s) | '
            f'{c["hops"]} hops, {c["path_m"]:.1f} m | '
            f'{"reached" if loop["reached"] else "NOT reached"}, '
            f'{"COLLIDED" if loop["collided"] else "no collision"}, {loop["driven_m"]:.1f} m '
            f'driven in {loop["time_s"]:.0f} s, {loop["recoveries"]} recoveries |')
    return '\n'.join(lines) + '\n'


def place_first(path, name):
    """Move section ``name`` of the markdown file ``path`` to just after its title and preamble."""
    text = path.read_text()
    start, end = f'<!-- section: {name} -->', f'<!-- end: {name} -->'
    if start not in text or end not in text:
        return
    before, rest = text.split(start, 1)
    body, after = rest.split(end, 1)
    block = f'{start}{body}{end}\n'
    text = before.rstrip('\n') + '\n' + after
    first = text.find('<!-- section: ')
    text = text + '\n' + block if first < 0 else text[:first] + block + '\n' + text[first:]
    path.write_text(text.rstrip('\n') + '\n')


def scale_rows(scale):
    """Return the headline's rows of issue 24 (the scale section's figures), or none."""
    if not scale:
        return []
    rows = []
    by = {(r['size_m'], round(r['planning_resolution'], 3), r['cold_start']): r
          for r in scale['rows']}
    for resolution, target in ((0.2, '<= 0.2 s'), (1.0, '<= 20 ms')):
        r = by.get((100.0, resolution, 'sweep'))
        if r and r['first_s'] is not None:
            old = by.get((100.0, resolution, 'synchronous'))
            rows.append((f'goal to first command, 100 m map at {resolution:g} m '
                         f'({r["neurons"] / 1e6:.2f} M neurons), one process', target,
                         f'{1000.0 * r["first_s"]:.0f} ms ({r["first_passes"]} sweeps)' +
                         (f'; synchronous {old["first_s"]:.2f} s' if old and old['first_s']
                          else '')))
    firsts = sorted(r['first_s'] for r in scale.get('seeds', []) if r['first_s'] is not None)
    if len(firsts) > 1:
        rows.append((f'the same at 0.2 m on {len(scale["seeds"])} maps (seeds), median / worst',
                     '<= 0.2 s', f'{1000.0 * statistics.median(firsts):.0f} ms / '
                     f'{1000.0 * firsts[-1]:.0f} ms'))
    if 'sweep' in scale.get('exponents', {}):
        rows.append(('cold start against neurons, fitted exponent', '<= 1.1',
                     f'{scale["exponents"]["sweep"]:.2f} (synchronous '
                     f'{scale["exponents"].get("synchronous", float("nan")):.2f})'))
    r = by.get((100.0, 0.2, 'sweep'))
    if r:
        rows.append(('peak memory at 6 M neurons', '<= 426 MB (355 MB + 20 %)',
                     f'{r["peak_mb"]:.0f} MB'))
    big = by.get((200.0, 0.2, 'sweep'))
    if big:
        rows.append(('200 m x 200 m at 0.2 m (24 M neurons): plans, peak memory', '<= 2 GiB',
                     f'{"planned" if big["reached"] else "NOT planned"} in {big["full_s"]:.2f} '
                     f's, {big["peak_mb"]:.0f} MB'))
    topics = scale.get('topics')
    if topics and topics['cold_start_s']:
        colds = topics['cold_start_s']
        rows.append(('goal to first command at 6 M neurons, over topics', '<= 0.3 s',
                     f'{1000.0 * statistics.median(colds):.0f} ms median of {len(colds)} '
                     f'(worst {1000.0 * max(colds):.0f} ms)'))
        if topics['reaction_ms']:
            rows.append(('obstacle reaction over topics at 6 M neurons, median / worst',
                         '<= 25 ms', f'{topics["reaction_median_ms"]:.1f} ms / '
                         f'{topics["reaction_worst_ms"]:.1f} ms'))
    if r and 'reaction_ms' in r:
        rows.append(('6 M neurons, settled: reaction to a box (one process)', '<= 25 ms',
                     f'{r["reaction_ms"]:.1f} ms; a cycle {r["settled_cycle_ms"]:.2f} ms '
                     f'settled, {r["steady_cycle_ms"]:.0f} ms right after the first command'))
    return rows


def headline_section(out):
    """Return the markdown of the headline table: each target of issue 10 and what was measured."""
    topics, core = out['topics'], out['cold_start']
    colds = topics['cold_start_s']
    default = FieldParams().kernel
    label = {'numba': 'ext numba', 'auto': 'ext numba', 'numpy': 'ext numpy',
             'logsumexp': 'log-sum-exp'}.get(default, default)
    rows = [('cold start, goal to first command, house (over topics)', '<= 0.3 s',
             f'{statistics.median(colds):.2f} s median of {len(colds)} (best {min(colds):.2f} s, '
             f'worst {max(colds):.2f} s; {core["hops"]} hops, {core["ms_per_update"]:.1f} ms per '
             'update)'
             if colds else 'not measured')]
    if topics['reaction_ms']:
        rows.append(('obstacle reaction over topics, median / worst', '<= 10 ms / <= 25 ms',
                     f'{topics["reaction_median_ms"]:.1f} ms / {topics["reaction_worst_ms"]:.1f}'
                     f' ms ({len(topics["reaction_ms"])} trials, 99th percentile '
                     f'{topics["reaction_p99_ms"]:.1f} ms)'))
    for variant in (label, label + ' threaded'):
        ratios = [f'{row["grid"].split(" x 24")[0]}: {row[variant] / row["CSR product"]:.2f} x'
                  for row in out.get('kernels', {}).get('rows', [])
                  if row.get(variant) and row.get('CSR product')]
        if ratios:
            what = ('default kernel' if variant == label else 'kernel_threads: 0')
            rows.append((f'full update x 24 headings, {what} ({variant}) / CSR product',
                         '<= 1.0 x at every size', ', '.join(ratios)))
    for name, row in out.get('nav2_maps', {}).items():
        c, loop = row['coarse'], row['closed_loop']
        native = row.get('native')
        native = '' if native is None else f' ({native["plan_s"]:.1f} s native)'
        rows.append((f'{name}: full plan at {c["resolution"]:g} m (native 5 cm)',
                     '<= 2 s' if name == 'depot' else '-', f'{c["plan_s"]:.2f} s{native}'))
        rows.append((f'{name}: closed loop, small car', 'reached, no collision',
                     f'{"reached" if loop["reached"] else "NOT reached"}, '
                     f'{"COLLIDED" if loop["collided"] else "no collision"}'))
    rows += scale_rows(out.get('scale'))
    lines = ['## Headline', '',
             'Written by `make bench` (`python -m neurodyn_nav bench`) in one run on this '
             'machine (2 cores shared with other work; figures, not timed tests).', '',
             '| measure | target (issues 10 and 24) | measured |', '|---|---|---|']
    lines += [f'| {a} | {b} | {c} |' for a, b, c in rows]
    return '\n'.join(lines) + '\n'
