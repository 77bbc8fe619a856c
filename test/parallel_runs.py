"""Headless closed-loop runs on both cores: a spawned pool, for tests that run many of them."""

import multiprocessing

from neurodyn_nav.core.runner import run, RunOptions
from neurodyn_nav.core.scenario import load_scenario


def closed_loop_figures(job):
    """Run ``job`` = (scenario path, tracking); return its picklable figures."""
    path, tracking = job
    result = run(load_scenario(path), options=RunOptions(tracking=tracking))
    figures = {key: result[key] for key in ('reached', 'collided', 'time_s', 'path_length',
                                            'tracking_metrics')}
    figures['trajectory_length'] = len(result['trajectory'])
    figures['commands_length'] = len(result['commands'])
    return figures


def closed_loops(jobs, workers=2):
    """Return ``{job: figures}`` for every (scenario path, tracking) job, ``workers`` at once."""
    jobs = [(str(path), tracking) for path, tracking in jobs]
    with multiprocessing.get_context('spawn').Pool(workers) as pool:
        return dict(zip(jobs, pool.map(closed_loop_figures, jobs)))
