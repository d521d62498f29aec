"""
The run's PNG figures: the collection in BD space and what the robot controls.

``bd_space.png`` shows every member's BD, coloured by whether it moves an
object of interest when re-run without distraction. ``object_positions.png``
(object arrangement, like the paper's Fig. 4) shows both objects' final
positions; ``puck_trajectories.png`` (air hockey, like Fig. 5) the non-random
puck's trajectories. Both use the distraction-free re-evaluation.
"""

import pathlib

import numpy as np

from raed_ros import paper

# Trajectories drawn at most, so a 15000-iteration collection stays legible.
MAX_TRAJECTORIES = 2000


def _pyplot():
    # Chosen here, not at import: a headless run must never need a display.
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot
    return matplotlib.pyplot


def _title(run_config):
    return (f'{run_config.scenario}  {run_config.method}  p={run_config.stochasticity:g}  '
            f'seed {run_config.seed}')


def _table(axes):
    axes.set_xlim(0, paper.TABLE_SIZE[0])
    axes.set_ylim(0, paper.TABLE_SIZE[1])
    axes.set_aspect('equal')
    axes.set_xlabel('x')
    axes.set_ylabel('y')


def bd_space(path, arrays, run_config):
    """Write the collection's BDs, moving vs no-move members."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(5, 5))
    bds = arrays['bds']
    moves = arrays['clean_moved'].any(axis=1) if len(bds) else np.zeros(0, bool)
    axes.scatter(bds[moves, 0], bds[moves, 1], s=3, label='moves an object of interest')
    axes.scatter(bds[~moves, 0], bds[~moves, 1], s=6, c='tab:red', label='no-move')
    axes.set_xlabel('BD 1')
    axes.set_ylabel('BD 2')
    axes.set_title(f'collection in BD space ({len(bds)})\n{_title(run_config)}', fontsize=9)
    axes.legend(fontsize=7, loc='best')
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def object_positions(path, arrays, run_config):
    """Write both objects' final positions after running every member (Fig. 4)."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(5, 5))
    final = arrays['clean_final_positions']
    for index, start in enumerate(paper.ARRANGEMENT_OBJECT_STARTS):
        axes.scatter(final[:, index, 0], final[:, index, 1], s=3, alpha=0.5,
                     label=f'object {index + 1}')
        axes.plot(*start, 'k+', markersize=10)
    _table(axes)
    axes.set_title(f'final object positions\n{_title(run_config)}', fontsize=9)
    axes.legend(fontsize=7, loc='best')
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def puck_trajectories(path, arrays, run_config):
    """Write the non-random puck's trajectories of the members (Fig. 5)."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(5, 5))
    trajectories = arrays['clean_trajectories'][:MAX_TRAJECTORIES]
    for trajectory in trajectories:
        axes.plot(trajectory[:, 0], trajectory[:, 1], linewidth=0.4, alpha=0.4)
    axes.plot(*paper.PUCK_START, 'k+', markersize=10)
    _table(axes)
    axes.set_title(f'puck trajectories ({len(trajectories)})\n{_title(run_config)}',
                   fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def write_all(folder, scenario, arrays, run_config):
    """Write every figure of the run into ``folder``; return their paths."""
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if 'clean_moved' not in arrays:
        return []
    paths = [folder / 'bd_space.png']
    bd_space(paths[0], arrays, run_config)
    if scenario == 'object_arrangement':
        paths.append(folder / 'object_positions.png')
        object_positions(paths[-1], arrays, run_config)
    else:
        paths.append(folder / 'puck_trajectories.png')
        puck_trajectories(paths[-1], arrays, run_config)
    return paths
