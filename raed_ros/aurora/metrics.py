"""
The paper's two performance metrics (Sec. 4.3), computed from ground truth.

* Behavioural diversity. Object arrangement: for each object, the variance of
  its final position across the collection, taken as the mean of the x and y
  variances, then averaged over the two objects. Air hockey: for each element
  (sampled instant) of the non-random puck's trajectory, the mean of the x and y
  variances across the collection, then averaged over the elements. Both are the
  mean of the population variances (ddof = 0) over every (object or element,
  axis) cell, so the two scenarios share one formula.
* No-move shares. ``no_move``: share of members that move no object of interest
  (air hockey: the non-random puck). ``no_move_both`` (object arrangement only):
  share that do not move both objects, i.e. move at most one (Fig. 6b).
"""

import numpy as np

METRIC_KEYS = {
    'object_arrangement': ('diversity', 'no_move', 'no_move_both'),
    'air_hockey': ('diversity', 'no_move'),
}
AS_HAPPENED = '_as_happened'


def diversity(samples):
    """
    Return the mean population variance across members of ``samples``.

    ``samples`` is (members, elements, 2): final positions per object of interest
    (object arrangement) or trajectory samples of the non-random puck (air hockey).
    """
    samples = np.asarray(samples, dtype=np.float64)
    if len(samples) == 0:
        return float('nan')
    return float(np.var(samples, axis=0).mean())


def no_move_share(moved):
    """Return the share of members whose ``moved`` row (objects of interest) is all False."""
    moved = np.asarray(moved, dtype=bool)
    if len(moved) == 0:
        return float('nan')
    return float(np.mean(~moved.any(axis=1)))


def no_move_both_share(moved):
    """Return the share of members that do not move every object of interest."""
    moved = np.asarray(moved, dtype=bool)
    if len(moved) == 0:
        return float('nan')
    return float(np.mean(~moved.all(axis=1)))


def compute(scenario, final_positions, moved, trajectories=None, suffix=''):
    """
    Return the scenario's metrics as ``{key + suffix: value}``.

    ``final_positions`` (N, objects, 2) and ``moved`` (N, objects) always;
    ``trajectories`` (N, T, 2) for air hockey, where diversity is measured on them.
    """
    if scenario == 'air_hockey':
        if trajectories is None:
            raise ValueError('air hockey diversity needs the puck trajectories')
        values = {'diversity': diversity(trajectories), 'no_move': no_move_share(moved)}
    elif scenario == 'object_arrangement':
        values = {'diversity': diversity(final_positions), 'no_move': no_move_share(moved),
                  'no_move_both': no_move_both_share(moved)}
    else:
        raise ValueError(f'scenario: unknown {scenario!r}')
    return {key + suffix: value for key, value in values.items()}


def metric_names(scenario):
    """Return every metric column for ``scenario``: clean ones, then as happened."""
    keys = METRIC_KEYS[scenario]
    return keys + tuple(key + AS_HAPPENED for key in keys)
