"""
aurora_node: AURORA's ask / tell loop with episodes run by the graph.

Each iteration it asks :class:`raed_ros.aurora.Aurora` for a batch, publishes
the controller targets, gathers the observations and ground truth by stamp
(:class:`raed_ros.nodes.episode_client.EpisodeClient`), tells the core (which
trains on schedule) and records the iteration with the run recorder, so the
run directory is the one ``raed run`` leaves. It publishes the collection's
BDs (PointCloud2) and the run metrics (DiagnosticArray) after every iteration.
SIGINT / SIGTERM: it stops between messages, or in the middle of a training,
writes a checkpoint and exits 0; ``resume: true`` continues from it. A stop
during a training or the metrics' distraction-free re-evaluation abandons the
iteration (its batch is re-run on resume) rather than finish a training of
minutes or wait for a simulator that may never answer.

Exit status: 0 done or stopped cleanly; 1 the graph never came up (or a full
disk); 2 a bad parameter or checkpoint; 3 results off the run's own
distraction draw; 4 the real cell halted (a persistent fault); 5 every
simulator was dropped for not finishing episodes. Each stop
after the start keeps the checkpoint.
"""


from diagnostic_msgs.msg import DiagnosticArray
from raed_ros import lifeline, run_identity
from raed_ros.contract import topics
from raed_ros.nodes import convert, episode_client, launcher, qos, runtime
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

# The node name of the publisher of results (the nodes' default name).
SIMULATOR_NODE = 'simulator_node'
# The nodes that publish results: simulators, and a real cell's bridge.
CELL_NODES = (SIMULATOR_NODE, 'episode_bridge_node')
NODE_PARAMETERS = {
    'out_dir': 'runs/cell',                  # run directory (the files of `raed run`)
    'resume': False,                         # continue from out_dir/checkpoint.pt
    # Subscribers the command topic must have before the first batch goes out:
    # the simulator, plus the distraction node when one is part of the graph.
    'expected_command_subscribers': 1,
    'graph_wait_s': 120.0,                   # give up (exit 1) if the graph is not up by then
    'result_timeout_s': 120.0,               # re-send episodes without results after this
    'max_resends': 2,
    'observation_reliability': 'reliable',   # best_effort for a best-effort observation publisher
    'bd_frame': 'bd_space',                  # frame_id of the BD point cloud
    # A real cell (episode_bridge_node) has no simulator's extras: false here
    # means the run goes on without ground_truth (metrics empty) or without
    # clean_targets / ground_truth/distraction (distraction-free metrics empty).
    'ground_truth': True,
    'clean_metrics': True,
    # Seconds per episode on the cell, reset included (0: use result_timeout_s);
    # a batch then waits 2 x batch x this before re-sending.
    'episode_time_s': 0.0,
    'progress_every_s': 30.0,                # a progress line with episodes done / batch, ETA
    # Simulators that pull work: one silent for lost_factor x its median chunk
    # time (at least lost_floor_s) is lost and its episodes go to the others.
    'lost_floor_s': 5.0,
    'lost_factor': 10.0,
    # ... one that holds episodes past that deadline max_misses times in a row,
    # finishing none, is dropped for the run; with every simulator dropped and
    # none new for no_simulator_timeout_s the run stops (exit 5, checkpoint kept).
    'max_misses': 3,
    'no_simulator_timeout_s': 60.0,
    # This run's id, <seed>-<hex tag> (raed cell gives every node of its graph the
    # same one); empty: a fresh one. Every episode id on the wire carries the tag,
    # so another run on the same ROS domain is told apart (raed_ros.run_identity).
    'run_id': '',
    # Check every applied distraction against this run's own draw (raed cell turns it
    # off with --no-distraction-node, where the cell runs distraction-free by design).
    'check_distractions': True,
}


class AuroraNode(Node):
    """Parameters, live-state publishers and the episode client of the AURORA node."""

    def __init__(self, executor, stop):
        """Declare parameters and create the publishers and the episode client."""
        super().__init__('aurora_node')
        self.run = runtime.declare_run_parameters(self)
        self.params = runtime.declare_node_parameters(self, NODE_PARAMETERS, 'aurora_node')
        runtime.warn_undeclared(self)
        self.params.update(scenario=self.run.scenario,
                           trajectory_samples=self.run.cell.trajectory_samples,
                           batch_size=self.run.aurora.batch_size)
        if not self.params['run_id']:
            self.params['run_id'] = run_identity.new_run_id(self.run.seed)
        self.params['run_tag'] = run_identity.parse_run_id(self.params['run_id'])
        self.get_logger().info(f'run id {self.params["run_id"]}')
        self.client = episode_client.EpisodeClient(self, executor, stop, self.params)
        if self.params['check_distractions']:
            from raed_ros.cell import draw_for_run
            self.client.expected_distraction = lambda e: draw_for_run(self.run, [e])[0]
        self.bds = self.create_publisher(PointCloud2, topics.COLLECTION_BDS, qos.LATCHED)
        self.diagnostics = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                 qos.LATCHED)
        # From here on, what arrives while the run trains or records is taken too.
        self.client.busy_drain.start()

    def destroy_node(self):
        """Stop taking messages in the background, then destroy the node."""
        client = getattr(self, 'client', None)
        if client is not None:
            client.busy_drain.stop()
        return super().destroy_node()

    def publish_state(self, search, report, metrics):
        """Publish the collection in BD space and the latest metrics."""
        stamp = self.get_clock().now().to_msg()
        bds = search.collection['bds'] if len(search.collection) else []
        self.bds.publish(convert.bds_to_point_cloud(bds, self.params['bd_frame'], stamp))
        values = {'iteration': report.iteration, 'iterations': search.iterations,
                  'collection_size': report.collection_size, 'threshold': report.threshold,
                  'added': report.added, 'rejected': len(report.rejected),
                  'missing': len(report.missing), 'trained': report.trained}
        values.update(metrics or {})
        self.diagnostics.publish(convert.metrics_to_diagnostics(values, stamp))


class PublisherWatch:
    """
    Warn once about each publisher of a result topic that is not a cell node.

    Simulators are named ``simulator_node`` or ``simulator_node_<k>`` (``raed
    cell --simulators N``); a real cell's bridge ``episode_bridge_node``.

    Any participant on the domain may publish results, and the first result
    for an episode wins; rclpy does not say which publisher sent a message
    (its message info has no publisher gid), so results cannot be filtered by
    sender. This at least names every other publisher in the log. Node names
    are chosen by the publisher itself: a hint, not an authentication (see
    README "Security").
    """

    def __init__(self, node, subscriptions, expected=CELL_NODES):
        """Watch the publishers of ``subscriptions`` (their resolved topics)."""
        self.node = node
        self.topics = [subscription.topic_name for subscription in subscriptions]
        self.expected = tuple(expected)
        self.reported = set()

    def check(self):
        """Log each publisher not named as one of ``expected`` that was not reported yet."""
        for topic in self.topics:
            for info in self.node.get_publishers_info_by_topic(topic):
                key = (topic, bytes(info.endpoint_gid))
                if info.node_name.startswith(self.expected) or key in self.reported:
                    continue
                self.reported.add(key)
                self.node.get_logger().warning(
                    f'{topic} has a publisher that is not a cell node '
                    f'({" or ".join(self.expected)}): '
                    f'{info.node_namespace.rstrip("/")}/{info.node_name}; results are taken '
                    'from any publisher on the domain (README "Security")')


class _Stopped(Exception):
    """A stop request arrived while a batch was out; the batch stays pending."""


def log_report(logger, report):
    """Log one line of progress and every result the core rejected."""
    for episode_id, reason in report.rejected:
        logger.warning(f'episode {episode_id} rejected: {reason}')
    trained = ', trained' if report.trained else ''
    logger.info(f'iteration {report.iteration}: collection {report.collection_size}, '
                f'added {report.added}, L {report.threshold:.4g}{trained}')


def graph_evaluator(client, stop):
    """Return ``evaluate(batch)`` for the runner: the batch's results, in batch order."""
    def evaluate(batch):
        ids, observations, truths = client.evaluate(batch.episode_ids, batch.controllers)
        if stop:
            raise _Stopped()
        results = dict(zip(ids, zip(observations, truths)))
        # An episode that never came back is told as None: the core rejects it
        # with a reason and the iteration goes on with the others.
        ordered = [results.get(int(e), (None, None)) for e in batch.episode_ids]
        return [o for o, _ in ordered], [t for _, t in ordered]
    return evaluate


def drive(node, recorder, search, stop):
    """Run iterations until the budget is spent or a stop is requested; return status."""
    from raed_ros.aurora.runner import Interrupted, run_iteration
    logger = node.get_logger()
    # The launcher gives the peers their priority back at this line (launcher.STARTED_MARK).
    logger.info(f'{launcher.STARTED_MARK} (simulator and distraction nodes, up to '
                f'{node.params["graph_wait_s"]:g} s)')
    if not node.client.wait_for_graph():
        if stop:
            return 0
        logger.error(f'the graph did not come up within {node.params["graph_wait_s"]} s '
                     '(is simulator_node running?)')
        return 1
    logger.info(f'graph ready; starting after iteration {search.iteration} of '
                f'{search.iterations}')
    evaluate = graph_evaluator(node.client, stop)
    watch = PublisherWatch(node, node.client.subscriptions)
    while not search.done and not stop:
        watch.check()
        try:
            # A stop in a training or a re-evaluation leaves the search as it
            # was before the batch's results were told; resume redoes it.
            report = run_iteration(search, recorder, evaluate, stop)
        except (_Stopped, episode_client.StopRequested, Interrupted):
            break
        except episode_client.InconsistentResults as error:
            logger.error(f'{error}; distraction publishers: '
                         f'{publishers(node, topics.DISTRACTIONS)}. The checkpoint keeps '
                         'the run before this batch')
            recorder.checkpoint(search)
            return 3
        except episode_client.NoSimulatorLeft as error:
            logger.error(f'{error}. The run stops; the checkpoint keeps it before this batch: '
                         'restart the simulators, then resume (resume: true, raed cell '
                         '--resume)')
            recorder.checkpoint(search)
            return 5
        except episode_client.CellHalted as error:
            logger.error(f'{error}. The run stops; the checkpoint keeps it before this batch: '
                         'fix the cell, then resume (resume: true, raed cell --resume)')
            recorder.checkpoint(search)
            return 4
        log_report(logger, report)
        node.publish_state(search, report, recorder.last_metrics)
    return 0


def publishers(node, topic):
    """Return the node names publishing ``topic`` (relative to the node), for a log line."""
    name = node.resolve_topic_name(topic)
    found = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                    for i in node.get_publishers_info_by_topic(name)})
    return ', '.join(found) or 'none'


def metrics_off(params, scenario):
    """Return (metric names a cell without ground truth / clean re-runs cannot give, why)."""
    from raed_ros.aurora import metrics
    names = metrics.metric_names(scenario)
    if not params['ground_truth']:
        return names, 'ground_truth: false (the cell publishes no ground truth)'
    if not params['clean_metrics']:
        return (tuple(n for n in names if not n.endswith(metrics.AS_HAPPENED)),
                'clean_metrics: false (no clean_targets re-runs without distraction)')
    return (), ''


def partial_recorder(node):
    """
    Return the run recorder; with metrics off, one that leaves them empty (not zero).

    An empty metric is None: an empty cell in metrics.csv, null in summary.json.
    """
    from raed_ros.aurora import metrics, runner
    off, why = metrics_off(node.params, node.run.scenario)

    class PartialRecorder(runner.RunRecorder):
        def clean_ground_truth(self, search):
            return {}     # nothing is re-run: no clean_* arrays, no figures from them

        def measure(self, search):
            values = dict.fromkeys(metrics.metric_names(self.scenario))
            if len(search.collection) and node.params['ground_truth']:
                values.update(self.as_happened(search))
            return values, 0.0

    if not off:
        # The metrics' distraction-free re-evaluation runs on the simulator node too.
        return runner.RunRecorder(node.params['out_dir'], node.run,
                                  clean_evaluator=node.client.clean_evaluate)
    node.get_logger().info(f'metrics off: {", ".join(off)} left empty: {why}')
    return PartialRecorder(node.params['out_dir'], node.run)


def main(args=None):
    """Run the AURORA node; exit 0 when the run is complete or stopped cleanly."""
    from raed_ros.aurora import runner
    stop, executor = runtime.start(args)
    node = runtime.create_or_refuse(AuroraNode, executor, stop)
    executor.add_node(node)
    logger = node.get_logger()
    recorder = partial_recorder(node)
    try:
        search = runner.start_or_resume(node.run, recorder, node.params['resume'])
        if search.done and recorder.path('summary').is_file():
            logger.info(f'{recorder.out_dir} holds a finished run; nothing to do')
            return 0
        status = drive(node, recorder, search, stop)
        if not stop and status == 0:
            try:
                summary = recorder.finish(search)
                logger.info(f'run complete: {summary}')
                return status
            except episode_client.StopRequested:
                pass  # stopped during the final re-evaluation: checkpoint below
        if stop:
            logger.info(f'{stop.signal_name or "stop"}: writing a checkpoint')
            recorder.checkpoint(search)
        return status
    except ValueError as error:
        logger.error(str(error))
        return 2
    except (OSError, RuntimeError) as failure:    # a full disk
        from raed_ros.aurora.checkpoint import describe_write_failure
        line = describe_write_failure(failure, recorder.out_dir, 'resume')
        if line is None:
            raise
        logger.error(line)
        return 1
    finally:
        runtime.finish(node, executor)


if __name__ == '__main__':
    # Everything is saved and shut down when main returns: exit at once.
    lifeline.exit_now(main())
