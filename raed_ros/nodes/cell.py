"""
``raed cell``: run AURORA through the ROS 2 node graph, one process per node.

Starts simulator_node, distraction_node and aurora_node with the same config
(a ROS params file, ``--ros-args --params-file``), streams their output, and
stops every child when aurora_node exits, when one of them dies, on Ctrl-C /
SIGTERM, or at ``--timeout``. The run directory (``--out``) holds the same
files as ``raed run``.
"""

import pathlib

from raed_ros import lifeline
from raed_ros import run_config
from raed_ros.nodes import launcher
import yaml


def add_arguments(parser):
    """Register the options of ``raed cell``."""
    parser.add_argument('--config', help='run config, a ROS 2 params file (default: defaults)')
    parser.add_argument('--out', default='runs/cell', help='run directory (default runs/cell)')
    parser.add_argument('--resume', action='store_true', help='continue from OUT/checkpoint.pt')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a parameter, e.g. --set aurora.iterations=20')
    parser.add_argument('--namespace', default='', help='ROS namespace of the three nodes')
    parser.add_argument('--no-distraction-node', action='store_true',
                        help='leave the distraction node out (the cell runs distraction-free)')
    parser.add_argument('--timeout', type=float, default=None,
                        help='stop the graph after this many seconds')


def parse_overrides(pairs):
    """Turn ``['a.b=3', ...]`` into ``{'a.b': 3}`` (values read as YAML, like ``-p``)."""
    overrides = {}
    for pair in pairs:
        name, sep, text = pair.partition('=')
        if not sep or not name:
            raise ValueError(f'--set {pair!r}: expected NAME=VALUE')
        overrides[name] = yaml.safe_load(text)
    return overrides


def graph_commands(config_path, out_dir, resume=False, overrides=None, namespace='',
                   executables=None, distraction_node=True, node_parameters=None):
    """
    Return ``{node: argv}`` for the graph.

    ``executables`` maps node name -> program (as ``ros2 run`` resolves it);
    by default each node runs as ``python -m raed_ros.nodes.<node>``.
    ``node_parameters`` maps node name -> extra parameters for that node.
    """
    nodes = [n for n in launcher.NODES if distraction_node or n != 'distraction_node']
    extra = {name: {} for name in nodes}
    extra['aurora_node'].update({'out_dir': str(pathlib.Path(out_dir).resolve()),
                                 'resume': bool(resume),
                                 'expected_command_subscribers': 2 if distraction_node else 1})
    for name, values in (node_parameters or {}).items():
        extra[name].update(values)
    commands = {}
    for name in nodes:
        program = [executables[name]] if executables else launcher.module_command(name)
        parameters = dict(overrides or {})
        parameters.update(extra[name])
        commands[name] = program + launcher.node_arguments(config_path, parameters, namespace)
    return commands


def main(args):
    """Run the graph to completion; return aurora_node's exit status."""
    from raed_ros.nodes.runtime import StopFlag
    # Started by a sweep or a test: stop (and stop the graph) when it dies.
    parent = lifeline.expected_parent()
    stop = StopFlag(parent).install()
    if parent is not None:
        lifeline.die_with_parent(parent)
    try:
        overrides = parse_overrides(args.set)
        resolved = run_config.load(args.config, overrides)
    except ValueError as error:
        print(f'raed cell: {error}')
        return 2
    out_dir = pathlib.Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    print(f'raed cell: {resolved.scenario}, {resolved.method}, stochasticity '
          f'{resolved.stochasticity}, seed {resolved.seed} -> {out_dir}', flush=True)
    commands = graph_commands(args.config and str(pathlib.Path(args.config).resolve()),
                              out_dir, args.resume, overrides, args.namespace,
                              distraction_node=not args.no_distraction_node)
    with launcher.ProcessGraph(commands) as graph:
        graph.hurry = stop.repeated
        status = graph.wait(args.timeout, stop=lambda: bool(stop))
        if status == 130:
            print('raed cell: stopping; aurora_node writes its checkpoint (Ctrl-C again to '
                  'kill now)', flush=True)
    if status is not None and status < 0:
        # The main node died of a signal: say which, and exit as a shell would.
        print(f'raed cell: {launcher.describe_exit(launcher.MAIN_NODE, status)}', flush=True)
        status = 128 - status
    print(f'raed cell: finished with status {status}; run directory {out_dir}', flush=True)
    return status
