"""
``raed render``: PNGs of a scenario a person can check, like the paper's Fig. 2.

Writes into ``--out``: ``<scenario>_start.png`` (table, arm and objects at t = 0),
``<scenario>_pushing.png`` (the arm in contact with an object),
``<scenario>_observation.png`` and ``<scenario>_observation_distraction.png``
(the 40 x 40 observations of the same controller without and with a
distraction) and ``<scenario>_figure.png`` with all four side by side.
"""

import math
import pathlib

import numpy as np

from raed_ros import paper
from raed_ros.cell.config import CellConfig
from raed_ros.cell.distraction import draw_distraction
from raed_ros.cell.episode import run_episode
from raed_ros.cell.physics import cp, World
from raed_ros.cell.scenarios import scenario_spec

OBJECT_COLOURS = ('tab:orange', 'tab:green', 'tab:red')  # objects of interest, random puck


def add_arguments(parser):
    """Register the command-line options of ``raed render``."""
    parser.add_argument('--scenario', choices=paper.SCENARIOS, required=True)
    parser.add_argument('--out', required=True, help='directory for the PNGs')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed for the shown controller and distraction')


def _find_pushing(scenario, config, rng, tries=200):
    """Return (controller, step of first contact) for a random controller that pushes."""
    spec = scenario_spec(scenario)
    for _ in range(tries):
        controller = rng.random(spec.controller_dim)
        with World(scenario, config) as world:
            half = config.steps // 2
            world.set_targets(controller[:4])
            for step in range(config.steps):
                if step == half and spec.controller_dim == 8:
                    world.set_targets(controller[4:])
                world.step()
                velocity = [cp.cpBodyGetVelocity(b) for b in world.objects]
                if any(v.x or v.y for v in velocity):
                    return controller, step + 1
    raise RuntimeError(f'no pushing controller in {tries} tries')


def _world_at(scenario, config, controller, steps, distraction=None):
    world = World(scenario, config, distraction)
    half = config.steps // 2
    world.set_targets(controller[:4])
    for step in range(steps):
        if step == half and len(controller) == 8:
            world.set_targets(controller[4:])
        world.step()
    return world


def draw_scene(axes, world, title):
    """Draw table, walls, arm and objects of ``world`` onto matplotlib ``axes``."""
    from matplotlib import patches
    width, height = paper.TABLE_SIZE
    axes.add_patch(patches.Rectangle((0, 0), width, height, color='whitesmoke'))
    axes.add_patch(patches.Rectangle((-0.1, -0.1), width + 0.2, height + 0.2, fill=False,
                                     linewidth=4, edgecolor='dimgray'))
    half_w, half_h = paper.ROBOT_BASE_HALF_SIZE
    base_x, base_y = paper.ARM_BASE_POSITION
    axes.add_patch(patches.Rectangle((base_x - half_w, base_y - half_h), 2 * half_w,
                                     2 * half_h, color='black'))
    seg_w, seg_h = paper.ARM_SEGMENT_HALF_SIZE
    for i, (x, y, angle) in enumerate(world.link_poses()):
        corner = np.array([x, y]) + _rotate((-seg_w, -seg_h), angle)
        axes.add_patch(patches.Rectangle(corner, 2 * seg_w, 2 * seg_h,
                                         angle=math.degrees(angle),
                                         color=('tab:blue', 'tab:cyan')[i % 2]))
    for i, (x, y) in enumerate(world.object_positions()):
        axes.add_patch(patches.Circle((x, y), paper.OBJECT_RADIUS,
                                      color=OBJECT_COLOURS[min(i, 2)]))
    axes.set_xlim(-0.2, width + 0.2)
    axes.set_ylim(-0.2, height + 0.2)
    axes.set_aspect('equal')
    axes.set_title(title, fontsize=9)


def _rotate(vector, angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])


def draw_observation(axes, observation, title):
    """Show a 40 x 40 observation with row 0 at the top, as the camera sees it."""
    axes.imshow(observation, cmap='gray', vmin=0.0, vmax=1.0,
                extent=(0, paper.TABLE_SIZE[0], 0, paper.TABLE_SIZE[1]))
    axes.set_title(title, fontsize=9)


def _distraction_for(scenario, seed):
    for episode_id in range(1000):
        distraction = draw_distraction(scenario, 1.0, seed, episode_id)
        if distraction.kind == 'puck' or np.hypot(*distraction.force) > 30:
            return distraction
    raise RuntimeError('no visible distraction drawn')


def render(scenario, out_dir, seed=0, config=None):
    """Write the PNGs for ``scenario`` into ``out_dir``; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot
    config = CellConfig() if config is None else config
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    controller, contact_step = _find_pushing(scenario, config, rng)
    distraction = _distraction_for(scenario, seed)
    clean = run_episode(scenario, controller, None, config).observation
    distracted = run_episode(scenario, controller, distraction, config).observation
    name = scenario.replace('_', ' ')
    panels = []
    with World(scenario, config) as start:
        panels.append(('start', lambda ax: draw_scene(ax, start, f'{name}: start')))
        pushing = _world_at(scenario, config, controller, contact_step + 5)
        panels.append(('pushing', lambda ax: draw_scene(
            ax, pushing, f'arm pushing, t = {(contact_step + 5) * config.dt:.2f} s')))
        panels.append(('observation', lambda ax: draw_observation(
            ax, clean, 'observation, no distraction')))
        panels.append(('observation_distraction', lambda ax: draw_observation(
            ax, distracted, f'observation, distraction ({distraction.kind})')))
        paths = []
        for suffix, draw in panels:
            figure, axes = pyplot.subplots(figsize=(4, 4))
            draw(axes)
            path = out / f'{scenario}_{suffix}.png'
            figure.savefig(path, dpi=100, bbox_inches='tight')
            pyplot.close(figure)
            paths.append(path)
        figure, axes = pyplot.subplots(1, 4, figsize=(16, 4))
        for ax, (_, draw) in zip(axes, panels):
            draw(ax)
        path = out / f'{scenario}_figure.png'
        figure.savefig(path, dpi=100, bbox_inches='tight')
        pyplot.close(figure)
        paths.append(path)
        pushing.close()
    return paths


def main(args):
    """Run ``raed render``; print the written paths."""
    for path in render(args.scenario, args.out, seed=args.seed):
        print(path)
    return 0
