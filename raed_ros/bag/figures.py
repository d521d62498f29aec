"""
Figures of an analysed bag: metrics over iterations, outcomes, BD space, predictions.

``metrics.png``: diversity and no-move share per iteration (clean and as
happened). ``object_positions.png`` / ``puck_trajectories.png``: the final
collection's outcomes re-run without distraction (like Figs. 4 / 5, drawn by
the run's own figure code). ``bd_space.png``: the last recorded
``collection/bds`` coloured by whether the member's episode was distracted.
``predictions.png`` (with the run's ``model.pt``): observations, the model's
predictions and both thresholded at 0.5, like Appendix A (Figs. 7-11).
"""

import numpy as np

from raed_ros.aurora import figures as run_figures

PREDICTION_COLUMNS = 8


def _floats(rows, name):
    values = []
    for row in rows:
        try:
            values.append(float(row.get(name, '')))
        except (TypeError, ValueError):
            values.append(np.nan)
    return np.array(values)


def metrics_over_iterations(path, rows, run_config):
    """Write diversity and no-move over the iterations (clean and as happened)."""
    plt = run_figures._pyplot()
    iterations = [row['iteration'] for row in rows]
    figure, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for axis, name in zip(axes, ('diversity', 'no_move')):
        for suffix, style in (('', '-o'), ('_as_happened', '--x')):
            values = _floats(rows, name + suffix)
            keep = ~np.isnan(values)
            axis.plot(np.array(iterations)[keep], values[keep], style, markersize=3,
                      label=name + suffix)
        axis.set_xlabel('iteration')
        axis.set_title(name, fontsize=9)
        axis.legend(fontsize=7)
    figure.suptitle(run_figures._title(run_config), fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def bd_space(path, bds, distracted, run_config):
    """Write the collection in BD space, distracted episodes in another colour."""
    plt = run_figures._pyplot()
    figure, axes = plt.subplots(figsize=(5, 5))
    for mask, label in ((~distracted, 'not distracted'), (distracted, 'distracted')):
        axes.scatter(bds[mask, 0], bds[mask, 1], s=4, alpha=0.6,
                     label=f'{label} ({int(mask.sum())})')
    axes.set_xlabel('BD 1')
    axes.set_ylabel('BD 2')
    axes.legend(fontsize=7)
    axes.set_title(f'collection in BD space\n{run_figures._title(run_config)}', fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def predictions(path, observations, predicted, run_config):
    """Write observations, predictions and both thresholded at 0.5 (Appendix A)."""
    plt = run_figures._pyplot()
    count = min(PREDICTION_COLUMNS, len(observations))
    figure, axes = plt.subplots(4, count, figsize=(1.3 * count, 5.6), squeeze=False)
    rows = (('observation', observations), ('prediction', predicted),
            ('observation > 0.5', observations > 0.5), ('prediction > 0.5', predicted > 0.5))
    for r, (label, images) in enumerate(rows):
        for c in range(count):
            axis = axes[r][c]
            axis.imshow(images[c], cmap='gray', vmin=0, vmax=1)
            axis.set_xticks([])
            axis.set_yticks([])
        axes[r][0].set_ylabel(label, fontsize=7)
    figure.suptitle(f'model predictions\n{run_figures._title(run_config)}', fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def outcomes(folder, scenario, arrays, run_config):
    """Write final object positions (Fig. 4) or puck trajectories (Fig. 5); return the path."""
    if scenario == 'object_arrangement':
        path = folder / 'object_positions.png'
        run_figures.object_positions(path, arrays, run_config)
    else:
        path = folder / 'puck_trajectories.png'
        run_figures.puck_trajectories(path, arrays, run_config)
    return path
