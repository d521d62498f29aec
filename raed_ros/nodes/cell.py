"""
``raed cell``: run AURORA through the ROS 2 node graph, one process per node.

Starts simulator_node, distraction_node and aurora_node with the same config
(a ROS params file, ``--ros-args --params-file``), streams their output, and
stops every child when aurora_node exits, when one of them dies, on Ctrl-C /
SIGTERM, or at ``--timeout``. The run directory (``--out``) holds the same
files as ``raed run``. ``--simulators N`` starts N simulator nodes
(simulator_node, simulator_node_2, ...) that share each batch; a simulator or
the distraction node that dies is restarted (``--respawns`` times at most,
as launch's ``respawn``) and aurora_node re-sends what it held.
"""

import argparse
import pathlib

from raed_ros import config as config_io
from raed_ros import lifeline
from raed_ros import run_config
from raed_ros import run_identity
from raed_ros.contract import topics
from raed_ros.nodes import launcher, parameters

RECORDER_NODE = 'recorder_node'
SIMULATOR_NODE = 'simulator_node'
DEFAULT_RESPAWNS = 3


def simulator_names(count):
    """Return the node names of ``count`` simulators: simulator_node, simulator_node_2, ..."""
    if count < 1:
        raise ValueError(f'--simulators {count}: at least one simulator is needed')
    return [SIMULATOR_NODE] + [f'{SIMULATOR_NODE}_{k}' for k in range(2, count + 1)]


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
    parser.add_argument('--real-stand-in', action='store_true',
                        help='run on the live stand-in cell (camera + arm topics) through '
                             'episode_bridge_node instead of simulator_node')
    parser.add_argument('--arm-interface', default='joint_trajectory',
                        choices=('joint_trajectory', 'forward_position'),
                        help='with --real-stand-in: how the bridge drives the arm')
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='with --real-stand-in: sim seconds per wall second (0 = max)')
    parser.add_argument('--simulators', type=int, default=1, metavar='N',
                        help='simulator nodes sharing each batch (default 1)')
    parser.add_argument('--stopped-timeout', type=float, default=launcher.MAIN_STOPPED_S,
                        metavar='S',
                        help='a node stopped (SIGSTOP) is named after '
                             f'{launcher.STOPPED_REPORT_S:g} s; aurora_node stopped for S '
                             'seconds ends the graph, its checkpoint written (default '
                             f'{launcher.MAIN_STOPPED_S:g})')
    parser.add_argument('--respawns', type=int, default=DEFAULT_RESPAWNS, metavar='K',
                        help='restart a simulator or the distraction node that dies, at most '
                             f'K times each (default {DEFAULT_RESPAWNS}; 0: a death stops '
                             'the graph)')
    parser.add_argument('--record', nargs='?', const='mcap', choices=('mcap', 'sqlite3'),
                        help='also start recorder_node: the graph topics into OUT/bag')
    parser.add_argument('--record-camera', action='store_true',
                        help='with --real-stand-in --record: also record the camera stream '
                             '(episode windows only, see --record-camera-window)')
    parser.add_argument('--record-compression', choices=('zstd', 'lz4', 'none'),
                        help='with --record: MCAP chunk compression (default zstd; sqlite3: '
                             'zstd per message or none)')
    parser.add_argument('--record-camera-every', type=int, metavar='K',
                        help='with --record-camera: record every K-th camera frame (default 1)')
    parser.add_argument('--record-camera-window', action=argparse.BooleanOptionalAction,
                        help='with --record-camera: only frames received while an episode is '
                             'open (default on)')
    parser.add_argument('--record-on-death', choices=('respawn', 'warn'), default='respawn',
                        help='with --record: a recorder that dies is restarted into the next '
                             'bag (bag.1 ...; at most --respawns times, then warn) or, warn, '
                             'the run goes on unrecorded with a warning (default respawn)')


def recorder_parameters(args):
    """Return recorder_node's parameters from the ``--record-*`` flags; ValueError if wrong."""
    settings = {}
    camera = {'camera_every': getattr(args, 'record_camera_every', None),
              'camera_window': getattr(args, 'record_camera_window', None)}
    compression = getattr(args, 'record_compression', None)
    if compression is not None:
        from raed_ros.bag import writer
        writer.check_compression(getattr(args, 'record', None) or 'mcap', compression)
        settings['compression'] = compression
    given = {name: value for name, value in camera.items() if value is not None}
    if given and not getattr(args, 'record_camera', False):
        raise ValueError('--record-camera-every / --record-camera-window need --record-camera')
    if given.get('camera_every', 1) < 1:
        raise ValueError(f'--record-camera-every {given["camera_every"]}: at least 1')
    settings.update(given)
    if settings and not getattr(args, 'record', None):
        raise ValueError('--record-* options need --record')
    return settings


def node_parameter_names():
    """Return the names of every node's own parameters (not the run config's)."""
    return parameters.NODE_PARAMETER_NAMES


def for_node(node, overrides):
    """
    Return the ``--set`` overrides that go to ``node``.

    Run-config values go to every node; a node's own parameter
    (``result_timeout_s``, ``chunk_size`` ...) only to the nodes that declare it.
    """
    own = parameters.NODES.get(node, {})
    return {k: v for k, v in (overrides or {}).items()
            if k not in parameters.NODE_PARAMETER_NAMES or k in own}


def graph_commands(config_path, out_dir, resume=False, overrides=None, namespace='',
                   executables=None, distraction_node=True, node_parameters=None,
                   record=None, simulators=1, run_id=None):
    """
    Return ``{node: argv}`` for the graph.

    ``executables`` maps node name -> program (as ``ros2 run`` resolves it);
    by default each node runs as ``python -m raed_ros.nodes.<node>``.
    ``node_parameters`` maps node name -> extra parameters for that node.
    ``record`` (``mcap`` / ``sqlite3``) adds recorder_node, writing ``out_dir/bag``;
    aurora_node then also waits for it before the first batch. ``simulators``
    > 1 adds simulator_node_2 ... (the simulator_node program under another
    node name); aurora_node waits for all of them. ``run_id`` (see
    :mod:`raed_ros.run_identity`) is given to aurora_node, the simulators and the
    distraction node, so they serve this run only on a shared domain.
    """
    nodes = [n for n in launcher.NODES if distraction_node or n != 'distraction_node']
    names = simulator_names(simulators)
    nodes[nodes.index(SIMULATOR_NODE) + 1:nodes.index(SIMULATOR_NODE) + 1] = names[1:]
    if record:
        nodes.insert(0, RECORDER_NODE)
    extra = {name: {} for name in nodes}
    extra['aurora_node'].update({'out_dir': str(pathlib.Path(out_dir).resolve()),
                                 'resume': bool(resume),
                                 'expected_command_subscribers': (1 if distraction_node else 0)
                                 + simulators + (1 if record else 0)})
    if not distraction_node:   # the cell runs distraction-free by design: nothing to check
        extra['aurora_node']['check_distractions'] = False
    if record:
        extra[RECORDER_NODE].update({'out_dir': str(pathlib.Path(out_dir).resolve()),
                                     'storage': record})
        if not distraction_node:   # nobody publishes the verdicts
            from raed_ros.bag.graph import DEFAULT_TOPICS
            extra[RECORDER_NODE]['topics'] = [t for t in DEFAULT_TOPICS if t != 'distractions']
    if run_id:
        for name in nodes:
            extra[name]['run_id'] = run_id
    for name, values in (node_parameters or {}).items():
        extra[name].update(values)
    commands = {}
    for name in nodes:
        program_name = SIMULATOR_NODE if name in names else name
        program = [executables[program_name]] if executables and program_name in executables \
            else launcher.module_command(program_name)
        parameters = for_node(program_name, overrides)
        parameters.update(extra[name])
        commands[name] = program + launcher.node_arguments(config_path, parameters, namespace,
                                                           node=name)
        if name != program_name:
            commands[name] += ['-r', f'__node:={name}']
    return commands


STAND_IN_NODES = ('live_cell_node', 'episode_bridge_node', 'aurora_node')


def stand_in_commands(config_path, out_dir, resume=False, overrides=None, namespace='',
                      arm_interface='joint_trajectory', real_time_factor=1.0,
                      node_parameters=None, episode_time_s=None, record=None,
                      record_camera=False):
    """
    Return ``{node: argv}`` for the real-cell graph on the live stand-in cell.

    live_cell_node (the clock, camera and arm), episode_bridge_node (camera
    ground truth, ``arm_interface``) and aurora_node without a simulator's
    extras; every node runs with ``use_sim_time``. ``episode_time_s``
    (default: the episode's sim duration at the real-time factor, plus 1 s)
    sets aurora_node's wait for a batch. ``record`` (``mcap`` / ``sqlite3``) adds
    recorder_node with the real-cell topics (``raed_ros.bag.graph.REAL_CELL_TOPICS``)
    and, with ``record_camera``, live_cell_node's camera stream.
    """
    from raed_ros import run_config as run_config_module
    resolved = run_config_module.load(config_path, overrides, ignore=node_parameter_names())
    if episode_time_s is None:
        speed = real_time_factor if real_time_factor > 0 else 1.0
        episode_time_s = resolved.cell.duration_s / speed + 1.0
    extra = {
        'live_cell_node': {'real_time_factor': float(real_time_factor)},
        'episode_bridge_node': {'arm_interface': arm_interface, 'ground_truth': 'camera'},
        'aurora_node': {'out_dir': str(pathlib.Path(out_dir).resolve()), 'resume': bool(resume),
                        'expected_command_subscribers': 1, 'ground_truth': True,
                        'clean_metrics': False, 'episode_time_s': float(episode_time_s),
                        'observation_reliability': 'reliable'},
    }
    nodes = list(STAND_IN_NODES)
    if record:
        from raed_ros.bag.graph import REAL_CELL_TOPICS
        nodes.insert(0, RECORDER_NODE)
        extra['aurora_node']['expected_command_subscribers'] += 1
        extra[RECORDER_NODE] = {'out_dir': str(pathlib.Path(out_dir).resolve()),
                                'storage': record, 'topics': list(REAL_CELL_TOPICS),
                                'camera_topic': 'image' if record_camera else ''}
    elif record_camera:
        raise ValueError('--record-camera needs --record')
    for name, values in (node_parameters or {}).items():
        extra[name].update(values)
    if record and extra['episode_bridge_node'].get('ground_truth') == 'none':
        # Nobody publishes it; the recorder would wait for its publisher.
        extra[RECORDER_NODE]['topics'] = [t for t in extra[RECORDER_NODE]['topics']
                                          if t != topics.GROUND_TRUTH]
    commands = {}
    for name in nodes:
        parameters = for_node(name, overrides)
        parameters.update(extra[name])
        parameters['use_sim_time'] = True
        commands[name] = launcher.module_command(name) + launcher.node_arguments(
            config_path, parameters, namespace, node=name)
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
        overrides = config_io.parse_overrides(args.set)
        # Node parameters (result_timeout_s, chunk_size ...) may be set here and in the
        # config file as well; each goes to the nodes that declare it.
        resolved = run_config.load(args.config, overrides, ignore=node_parameter_names())
    except ValueError as error:
        print(f'raed cell: {error}')
        return 2
    out_dir = pathlib.Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    print(f'raed cell: {resolved.scenario}, {resolved.method}, stochasticity '
          f'{resolved.stochasticity}, seed {resolved.seed} -> {out_dir}', flush=True)
    config_path = args.config and str(pathlib.Path(args.config).resolve())
    if getattr(args, 'record_camera', False) and not getattr(args, 'real_stand_in', False):
        print('raed cell: --record-camera is for --real-stand-in (the simulated graph has '
              'no camera stream)')
        return 2
    try:
        recorder = recorder_parameters(args)
    except ValueError as error:
        print(f'raed cell: {error}')
        return 2
    recorder = {RECORDER_NODE: recorder} if recorder else None
    if getattr(args, 'real_stand_in', False):
        try:
            commands = stand_in_commands(config_path, out_dir, args.resume, overrides,
                                         args.namespace, args.arm_interface,
                                         args.real_time_factor, node_parameters=recorder,
                                         record=getattr(args, 'record', None),
                                         record_camera=getattr(args, 'record_camera', False))
        except ValueError as error:
            print(f'raed cell: {error}')
            return 2
    else:
        try:
            commands = graph_commands(config_path, out_dir, args.resume, overrides,
                                      args.namespace,
                                      distraction_node=not args.no_distraction_node,
                                      record=getattr(args, 'record', None),
                                      node_parameters=recorder,
                                      simulators=getattr(args, 'simulators', 1),
                                      run_id=run_identity.new_run_id(resolved.seed))
        except ValueError as error:
            print(f'raed cell: {error}')
            return 2
    respawns = getattr(args, 'respawns', DEFAULT_RESPAWNS)
    respawn = {name: respawns for name in commands
               if name.startswith(SIMULATOR_NODE) or name == 'distraction_node'}
    # An observer never ends the run: a recorder that dies is respawned into the next
    # bag (bag.1 ...) or, past its respawns or with --record-on-death warn, left out.
    observers = [RECORDER_NODE] if RECORDER_NODE in commands else []
    if observers and getattr(args, 'record_on_death', 'respawn') == 'respawn':
        respawn[RECORDER_NODE] = respawns
    with launcher.ProcessGraph(commands, respawn=respawn, optional=observers,
                               main_stopped_s=args.stopped_timeout) as graph:
        graph.hurry = stop.repeated
        status = graph.wait(args.timeout, stop=lambda: bool(stop))
        if status == 130:
            print('raed cell: stopping; aurora_node writes its checkpoint (Ctrl-C again to '
                  'kill now)', flush=True)
    restarts = respawns - graph.respawns_left.get(RECORDER_NODE, respawns)
    if observers and (graph.abandoned or restarts):
        print(f'raed cell: WARNING: recorder_node died during the run ({restarts} respawn(s)'
              f'{", then stayed down" if graph.abandoned else ""}): messages of that time '
              f'are not in the bag(s); raed repair-bag {out_dir} makes a cut bag readable',
              flush=True)
    if status is not None and status < 0:
        # The main node died of a signal: say which, and exit as a shell would.
        print(f'raed cell: {launcher.describe_exit(launcher.MAIN_NODE, status)}', flush=True)
        status = 128 - status
    print(f'raed cell: finished with status {status}; run directory {out_dir}', flush=True)
    return status
