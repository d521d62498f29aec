"""
``raed bench real``: how fast the real-cell graph runs episodes on the live stand-in.

Starts live_cell_node (camera at 640 x 480 rgb8 by default, 30 fps of sim
time) and episode_bridge_node (reset service, ``--arm-interface``, camera
ground truth) as processes, sends ``--episodes`` random controllers on
``controller_targets`` from this process, as aurora_node would, and times the
observations coming back. Prints one JSON line per episode, a line with the
run's details, then ``{"summary": {"episodes_per_s": ..., "sim_time_factor":
...}}``: episodes per wall second from the first command to the last result,
and sim seconds per wall second over the same span (read from /clock). With
``--real-time-factor 0`` (the default) the cell runs as fast as the graph
lets it, so the factor is what this machine reaches. The cell runs without
distraction, and each episode line gives the IoU of the observation with the
simulator's for the same controller (thresholded at 0.5), so a graph too slow
for its camera (frames lost) shows. The simulator's reference moves the arm as
the arm interface does: the stage schedule (``joint_trajectory``: the
simulator's episode itself), or the bridge's forward-position stream, whose
steps ramp each stage's line at ``command_rate_hz`` and at most
``max_joint_speed`` (:func:`streamed_observation`: a live cell stepped in this
process, the commands applied at their due times): that arm takes another
path than the stage schedule's, and pushes the objects elsewhere. The bridge
knows the 640 x 480 calibration's camera matrix (``corners_camera_k``), so other
sizes and aspects get their corners through the intrinsics (``--no-intrinsics``:
the preflight refuses another aspect).
"""

import json
import sys
import tempfile
import time

import numpy as np

from raed_ros.nodes import launcher


def add_arguments(parser):
    """Register the options of ``raed bench real``."""
    parser.add_argument('--scenario', default='air_hockey',
                        choices=('air_hockey', 'object_arrangement'))
    parser.add_argument('--episodes', type=int, default=8)
    parser.add_argument('--arm-interface', default='joint_trajectory',
                        choices=('joint_trajectory', 'forward_position'))
    parser.add_argument('--real-time-factor', type=float, default=0.0,
                        help="the cell's pace, sim s per wall s (0: as fast as it can)")
    parser.add_argument('--width', type=int, default=640)
    parser.add_argument('--height', type=int, default=480)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--no-intrinsics', action='store_true',
                        help="do not give the bridge the calibration's camera matrix "
                             '(corners_camera_k): a frame size of another aspect than 640 x 480 '
                             'then stops it at its preflight')
    parser.add_argument('--timeout', type=float, default=600.0)


def _commands(args):
    common = {'scenario': args.scenario, 'use_sim_time': True, 'stochasticity': 0.0}
    cell = dict(common, real_time_factor=args.real_time_factor, image_width=args.width,
                image_height=args.height)
    bridge = dict(common, arm_interface=args.arm_interface, ground_truth='camera')
    if not args.no_intrinsics:
        # The bridge's default corners are the stand-in camera's at 640 x 480; its
        # camera matrix there lets the bridge re-derive them for any other mode.
        from raed_ros.cell.stand_in_camera import CameraModel
        bridge['corners_camera_k'] = CameraModel().intrinsics().reshape(-1).tolist()
    return {'live_cell_node': launcher.module_command('live_cell_node')
            + launcher.node_arguments(parameters=cell),
            'episode_bridge_node': launcher.module_command('episode_bridge_node')
            + launcher.node_arguments(parameters=bridge)}


def _measure(args, log):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from raed_ros.cell import scenario_spec
    from raed_ros.contract import topics
    from raed_ros.nodes import convert, middleware, qos
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image, JointState

    middleware.use_batch_profile()
    rclpy.init()
    node = rclpy.create_node('bench_real')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    results, clock, observations = {}, [0.0], {}

    def on_image(msg):
        episode_id, observations[episode_id] = convert.image_to_observation(msg)
        results[episode_id] = (time.perf_counter(), 'ok')

    def on_status(msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            results[int(values['episode'])] = (time.perf_counter(), status.message)

    node.create_subscription(Image, topics.OBSERVATION, on_image, qos.EPISODE)
    node.create_subscription(DiagnosticArray, topics.EPISODE_STATUS, on_status, qos.EPISODE)
    node.create_subscription(Clock, '/clock', lambda m: clock.__setitem__(
        0, m.clock.sec + m.clock.nanosec * 1e-9), 1)
    commands = node.create_publisher(JointState, topics.CONTROLLER_TARGETS, qos.EPISODE)
    deadline = time.monotonic() + args.timeout
    try:
        while commands.get_subscription_count() < 1 or clock[0] == 0.0:
            if time.monotonic() > deadline:
                raise RuntimeError('the stand-in graph did not come up')
            executor.spin_once(timeout_sec=0.05)
        rng = np.random.default_rng(args.seed)
        dim = scenario_spec(args.scenario).controller_dim
        started, sim_started = time.perf_counter(), clock[0]
        controllers = rng.random((args.episodes, dim))
        for episode_id, controller in enumerate(controllers):
            commands.publish(convert.controller_to_joint_state(controller, episode_id))
        while len(results) < args.episodes:
            if time.monotonic() > deadline:
                raise RuntimeError(f'only {len(results)} of {args.episodes} episodes came back')
            executor.spin_once(timeout_sec=0.05)
        wall = max(t for t, _ in results.values()) - started
        sim = clock[0] - sim_started
    finally:
        node.destroy_node()
        rclpy.shutdown()
    for episode_id in sorted(results):
        at, outcome = results[episode_id]
        record = {'episode': episode_id, 'done_after_s': round(at - started, 3),
                  'outcome': outcome}
        if episode_id in observations:
            a = observations[episode_id] > 0.5
            b = reference_observation(args, controllers[episode_id]) > 0.5
            record['iou_with_simulator'] = round(float((a & b).sum() / max((a | b).sum(), 1)), 4)
        log(record)
    return wall, sim, sum(1 for _, o in results.values() if o == 'ok')


def streamed_observation(scenario, controller, rate_hz=None, max_speed=None, config=None):
    """
    Return the observation of ``controller`` driven by the bridge's forward-position stream.

    A distraction-free live cell stepped in this process from the home pose, each
    stream step applied at its due time (the bridge's defaults for the rate and
    the speed limit, the paper's joint range), observed as the simulator observes
    an episode (:func:`raed_ros.cell.episode.observation_of`).
    """
    from raed_ros import paper
    from raed_ros.bridge.commands import PositionStream
    from raed_ros.cell import CellConfig, live
    from raed_ros.cell.episode import observation_of
    from raed_ros.nodes.episode_bridge_node import NODE_PARAMETERS
    config = CellConfig() if config is None else config
    rate_hz = NODE_PARAMETERS['command_rate_hz'] if rate_hz is None else rate_hz
    max_speed = NODE_PARAMETERS['max_joint_speed'] if max_speed is None else max_speed
    stream = PositionStream(live.stage_points(scenario, controller, config),
                            [0.0] * paper.NUM_JOINTS, rate_hz, max_speed)
    cell = live.LiveCell(scenario, config)
    try:
        positions = [cell.scene()[1]]
        for step in range(config.steps):
            angles = stream.due(step * config.dt)
            if angles is not None:
                cell.command(angles)
            cell.step()
            positions.append(cell.scene()[1])
    finally:
        cell.close()
    paths = np.asarray(positions, dtype=np.float64)
    return observation_of(scenario, [paths[:, i] for i in range(paths.shape[1])])


def reference_observation(args, controller):
    """Return the simulator's observation of ``controller`` as ``--arm-interface`` moves it."""
    if args.arm_interface == 'forward_position':
        return streamed_observation(args.scenario, controller)
    from raed_ros.cell import run_episode
    return run_episode(args.scenario, controller).observation


def main(args):
    """Run the benchmark; print JSON lines ending with the summary."""
    def log(record):
        print(json.dumps(record), flush=True)
    lines = []
    with tempfile.TemporaryDirectory() as log_dir:
        graph = launcher.ProcessGraph(_commands(args), env={'ROS_LOG_DIR': log_dir},
                                      sink=lines.append, main='episode_bridge_node')
        with graph:
            try:
                wall, sim, ok = _measure(args, log)
            except RuntimeError as error:
                print('\n'.join(lines[-40:]), file=sys.stderr)
                print(f'raed bench real: {error}', file=sys.stderr)
                return 1
    log({'scenario': args.scenario, 'episodes': args.episodes, 'succeeded': ok,
         'arm_interface': args.arm_interface, 'image': f'{args.width}x{args.height}',
         'real_time_factor': args.real_time_factor, 'wall_s': round(wall, 3),
         'sim_s': round(sim, 3)})
    log({'summary': {'episodes_per_s': args.episodes / wall, 'sim_time_factor': sim / wall}})
    return 0
