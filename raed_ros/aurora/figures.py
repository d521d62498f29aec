"""
The run's PNG figures: the collection in BD space and what the robot controls.

``bd_space.png`` shows every member's BD, coloured by whether it moves an
object of interest when re-run without distraction. ``object_positions.png``
(object arrangement, like the paper's Fig. 4) shows both objects' final
positions; ``puck_trajectories.png`` (air hockey, like Fig. 5) the non-random
puck's trajectories. Both use the distraction-free re-evaluation.
``predictions.png`` (when the run's model is at hand) puts the network's
predictions next to the observations, both thresholded at 0.5 as in the paper's
Appendix A (Figs. 7-11), for a few members that move an object of interest.
"""

import pathlib

import numpy as np

from raed_ros import paper

# Trajectories drawn at most, so a 15000-iteration collection stays legible.
MAX_TRAJECTORIES = 2000
# Appendix A: "Pixel activations ... are thresholded at a value of 0.5".
THRESHOLD = 0.5
EXAMPLES = 4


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


def choose_examples(moved, count=EXAMPLES):
    """
    Return ``count`` member indices for the prediction grid, deterministically.

    Members that move an object of interest (distraction-free) come first, evenly
    spaced through the collection; the rest fill up when there are too few.
    """
    moved = np.asarray(moved, dtype=bool).reshape(len(moved), -1).any(axis=1)
    chosen = []
    for pool in (np.flatnonzero(moved), np.flatnonzero(~moved)):
        need = count - len(chosen)
        if need <= 0 or not len(pool):
            continue
        picks = np.unique(np.linspace(0, len(pool) - 1, min(need, len(pool))).round())
        chosen += [int(pool[int(i)]) for i in picks]
    return chosen


def prediction_grid(path, panels, title):
    """
    Write predictions next to observations, thresholded at 0.5 (Appendix A).

    ``panels`` is a list of ``(label, predictions, observations)``, each (k, 40, 40);
    one row per example, two columns (prediction, observation) per panel.
    """
    plt = _pyplot()
    rows = max(len(p[1]) for p in panels)
    figure, grid = plt.subplots(rows, 2 * len(panels), squeeze=False,
                                figsize=(2.1 * len(panels) * 2, 2.1 * rows + 0.6))
    for column, (label, predictions, observations) in enumerate(panels):
        for row in range(rows):
            for offset, (name, images) in enumerate((('prediction', predictions),
                                                     ('observation', observations))):
                axes = grid[row, 2 * column + offset]
                axes.set_xticks([])
                axes.set_yticks([])
                if row < len(images):
                    axes.imshow(np.asarray(images[row]) > THRESHOLD, cmap='gray_r',
                                vmin=0, vmax=1, interpolation='nearest')
                if row == 0:
                    axes.set_title(f'{label}: {name}', fontsize=8)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def run_predictions(representation, arrays, count=EXAMPLES):
    """Return (predictions, observations) of the grid's members of a collection."""
    chosen = choose_examples(arrays['clean_moved'], count)
    controllers = np.asarray(arrays['controllers'][chosen], dtype=np.float32)
    observations = np.asarray(arrays['observations'][chosen], dtype=np.float32)
    return representation.predict(controllers, observations), observations


def one_line_summary(summary):
    """Return the run's result in one line: size, diversity, no-move share."""
    diversity, no_move = summary.get('diversity'), summary.get('no_move')
    text = (f'{summary["method"]} at p = {summary["stochasticity"]:g}: '
            f'{summary["collection_size"]} controllers')
    if diversity is not None:
        text += f', diversity {diversity:.3f}'
    if no_move is not None:
        text += f', no-move {100 * no_move:.1f}%'
    return text


def write_all(folder, scenario, arrays, run_config, representation=None):
    """
    Write every figure of the run into ``folder``; return their paths.

    With the run's ``representation`` the prediction grid is drawn too.
    """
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
    if representation is not None and len(arrays['bds']):
        predictions, observations = run_predictions(representation, arrays)
        paths.append(folder / 'predictions.png')
        prediction_grid(paths[-1], [(run_config.method.upper(), predictions, observations)],
                        f'predictions next to observations, thresholded at {THRESHOLD}\n'
                        f'{_title(run_config)}')
    return paths
