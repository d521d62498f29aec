"""
The ``raed`` command line: one entry point, one subcommand per job.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``; modules are imported only when their command runs, so
``raed --help`` stays instant and does not import torch or rclpy.
"""

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS = {
    'render': ('raed_ros.cell.render', 'write PNGs of a scenario: start, pushing, observations'),
    'run': ('raed_ros.run', 'one AURORA run in-process (resumable)'),
    'cell': ('raed_ros.nodes.cell', 'start the ROS 2 node graph and run AURORA through it'),
    'experiment': ('raed_ros.experiment.sweep', 'the stochasticity sweep with its figures'),
    'calibrate': ('raed_ros.bridge.calibrate', 'find the table corners for episode_bridge_node'),
    'operator': ('raed_ros.nodes.operator_terminal',
                 "a real cell's operator: its state, scene_ready, a saved camera frame"),
    'analyze': ('raed_ros.bag.analyze', 'rebuild a recorded run from its bag, offline (no ROS)'),
    'replay': ('raed_ros.nodes.replay', "republish a bag's messages on the live graph"),
    'repair-bag': ('raed_ros.bag.repair', 'make a bag cut by SIGKILL readable again'),
    'discovery-server': ('raed_ros.nodes.discovery_server',
                         'a Fast DDS discovery server, for networks without multicast'),
}
BENCHMARKS = {
    'sim': ('raed_ros.bench.sim', 'episodes per second, batched vs one at a time'),
    'train': ('raed_ros.bench.train', 'seconds per training epoch, fast path vs float32'),
    'search': ('raed_ros.bench.search', 'collection add / rebuild cost and search share'),
    'graph': ('raed_ros.bench.graph', 'ROS graph overhead over the in-process run'),
    'scene': ('raed_ros.bench.scene', 'air-hockey scene statistics per servo gain'),
    'real': ('raed_ros.bench.real', 'episodes per second of the real-cell graph on the stand-in'),
}


class _Lazy:
    """Defer importing a subcommand's module until it is selected."""

    def __init__(self, module):
        self.module = module

    def load(self):
        return importlib.import_module(self.module)


def _add(subparsers, table):
    for name, (module, help_text) in table.items():
        lazy = _Lazy(module)
        parser = subparsers.add_parser(name, help=help_text, description=help_text)
        parser.set_defaults(_command=lazy)
        # Arguments are added only for the selected command (see main), so that
        # --help of one command does not import every other command's module.
        parser.set_defaults(_parser=parser)


def build_parser():
    """Return the top-level parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog='raed', description='raed_ros: AURORA with AE / RAED in a simulated robot cell.')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND')
    _add(subparsers, COMMANDS)
    bench = subparsers.add_parser('bench', help='benchmarks that print JSON lines',
                                  description='benchmarks that print JSON lines')
    bench_sub = bench.add_subparsers(dest='benchmark', metavar='BENCHMARK')
    _add(bench_sub, BENCHMARKS)
    return parser


def main(argv=None):
    """Parse ``argv`` and run the selected subcommand; return its exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    # First pass: find which command was chosen (its own options are unknown yet).
    # -h is held back so that the chosen command's help lists its own options.
    wants_help = [a for a in argv if a not in ('-h', '--help')]
    known, _ = parser.parse_known_args(wants_help)
    command = getattr(known, '_command', None)
    if command is None:
        if len(wants_help) < len(argv):
            parser.parse_args(argv)  # prints the help of the command named so far and exits
        parser.print_help()
        return 0 if not argv else 2
    try:
        module = command.load()
        try:
            # Choices come from registries, which load the plugins (RAED_PLUGINS) first.
            module.add_arguments(known._parser)
        except ValueError as error:
            print(f'{known._parser.prog}: {error}', file=sys.stderr)
            return 2
        args = parser.parse_args(argv)
        return int(module.main(args) or 0)
    except KeyboardInterrupt:
        # Ctrl-C before the command installed its own stop handler (while torch or
        # rclpy were still being imported): nothing half-written, no traceback.
        print(f'raed {known.command}: interrupted before it started', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
