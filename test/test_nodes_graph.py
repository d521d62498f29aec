"""
The whole graph: colcon-installed executables, ``raed cell``, stop / resume, junk.

Every graph run here must end with exactly the collection ``raed run``
(``run_inprocess``) builds for the same tiny config: same controllers, BDs,
observations and distractions, after one training.
"""

import os
import pathlib
import signal
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from raed_ros import run_config, run_identity
from raed_ros.aurora.recorder import config_document
from raed_ros.cell import Distraction
from raed_ros.contract import topics
from raed_ros.nodes import cell, convert, launcher, qos
from sensor_msgs.msg import Image, PointCloud2

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

REPO = pathlib.Path(__file__).resolve().parents[1]
# Tiny budget: 3 iterations of 16 episodes, training at iteration 2 (3 epochs).
TINY = {'scenario': 'air_hockey', 'method': 'raed', 'stochasticity': 0.5, 'seed': 4,
        'aurora.iterations': 3, 'aurora.batch_size': 16,
        'aurora.first_training_iteration': 2, 'aurora.training_frequency': 2,
        'aurora.metrics_every': 1, 'aurora.figures': False, 'training.max_epochs': 3}
COMPARED = ('controllers', 'bds', 'observations', 'episode_ids', 'distractions',
            'final_positions', 'trajectories')
RUN_FILES = ('config.yaml', 'metrics.csv', 'checkpoint.pt', 'collection.npz', 'model.pt',
             'summary.json')
GRAPH_TIMEOUT_S = 240.0


@pytest.fixture(scope='module')
def tiny_config(tmp_path_factory):
    path = tmp_path_factory.mktemp('config') / 'tiny.yaml'
    path.write_text(config_document(run_config.load(None, TINY)))
    return path


@pytest.fixture(scope='module')
def inprocess(tmp_path_factory, tiny_config):
    from raed_ros.aurora.runner import run_inprocess
    out = tmp_path_factory.mktemp('inprocess') / 'run'
    run_inprocess(run_config.load(tiny_config), out, progress=False)
    with np.load(out / 'collection.npz') as arrays:
        return {name: arrays[name] for name in COMPARED}


def assert_same_collection(run_dir, expected):
    for name in RUN_FILES:
        assert (run_dir / name).is_file(), name
    with np.load(run_dir / 'collection.npz') as arrays:
        for name in COMPARED:
            assert np.array_equal(arrays[name], expected[name], equal_nan=True), name


def colcon_install(tmp_path):
    """Build the package with colcon (as a ROS workspace would); return the install base."""
    command = [str(pathlib.Path(sys.executable).with_name('colcon')), '--log-base',
               str(tmp_path / 'log'), 'build', '--base-paths', str(REPO), '--build-base',
               str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install')]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return tmp_path / 'install'


def ros2run_executable(package, executable):
    """Resolve an executable as ``ros2 run`` does: ament index prefix + lib/<package>/<exe>."""
    from ament_index_python.packages import get_package_prefix
    path = os.path.join(get_package_prefix(package), 'lib', package, executable)
    assert os.path.isfile(path) and os.access(path, os.X_OK), path
    return path


def test_colcon_installed_nodes_build_the_collection_of_raed_run(
        ros_world, tmp_path, monkeypatch, tiny_config, inprocess):
    install = colcon_install(tmp_path)
    prefix = install / 'raed_ros'
    assert (prefix / 'share/ament_index/resource_index/packages/raed_ros').is_file()
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))    # what sourcing setup.sh does
    site = prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' \
        / 'site-packages'
    executables = {node: ros2run_executable('raed_ros', node) for node in launcher.NODES}
    assert all(str(path).startswith(str(prefix)) for path in executables.values())
    out = tmp_path / 'run'
    graph = ros_world.launch(cell.graph_commands(tiny_config, out, executables=executables),
                             env={'PYTHONPATH': str(site), 'AMENT_PREFIX_PATH': str(prefix)})
    status = graph.wait(GRAPH_TIMEOUT_S)
    assert status == 0, '\n'.join(ros_world.lines[-60:])
    assert_same_collection(out, inprocess)
    assert ros_world.log_contains('distraction node found')


class Injector:
    """
    Sends junk to the AURORA node for every episode it sees announced.

    Its topics are volatile: junk published before the injector's publishers
    have matched aurora_node's subscriptions is lost, so it injects only once
    they have (its own observation subscription is one of the images'
    matches), and keeps what it saw before for then.
    """

    def __init__(self, world):
        self.node = world.node('junk_injector')
        self.images = self.node.create_publisher(Image, topics.OBSERVATION, qos.EPISODE)
        self.truths = self.node.create_publisher(PointCloud2, topics.GROUND_TRUTH, qos.EPISODE)
        self.echoed = set()
        self.episodes = 0
        self.backlog = []
        self.node.create_subscription(DiagnosticArray, topics.DISTRACTIONS, self.on_verdict,
                                      qos.EPISODE)
        self.node.create_subscription(Image, topics.OBSERVATION, self.on_image, qos.EPISODE)

    def matched(self):
        return (self.images.get_subscription_count() >= 2
                and self.truths.get_subscription_count() >= 1)

    def on_verdict(self, msg):
        self.backlog += [e for e, _ in convert.message_to_distractions(msg, Distraction)]
        if self.matched():
            for episode_id in self.backlog:
                self.inject(episode_id)
            self.backlog = []

    def inject(self, episode_id):
        self.episodes += 1
        small = convert.observation_to_image(np.zeros((40, 40)), episode_id, 'camera')
        small.height = 39
        small.data = small.data[:39 * 160]
        rgb = convert.observation_to_image(np.zeros((40, 40)), episode_id, 'camera')
        rgb.encoding = 'rgb8'
        unknown = convert.observation_to_image(np.zeros((40, 40)), episode_id + 10 ** 6,
                                               'camera')
        for msg_out in (small, rgb, unknown):
            self.images.publish(msg_out)
        cloud = PointCloud2(header=small.header, height=1, width=1, point_step=8,
                            data=bytes(8))
        self.truths.publish(cloud)

    def on_image(self, msg):
        # Echo each genuine observation once: the AURORA node gets a duplicate stamp.
        episode_id = convert.stamp_episode(msg.header.stamp)
        _, local_id = run_identity.split_id(episode_id)   # the stamp carries the run tag
        if msg.height == 40 and msg.encoding == '32FC1' and local_id < 10 ** 6 \
                and episode_id not in self.echoed and self.matched():
            self.echoed.add(episode_id)
            self.images.publish(msg)


def test_raed_cell_drops_junk_stops_with_a_checkpoint_and_resumes_to_the_same_collection(
        ros_world, tmp_path, tiny_config, inprocess):
    world = ros_world
    injector = Injector(world)
    out = tmp_path / 'run'
    raed_cell = [sys.executable, '-m', 'raed_ros.cli', 'cell', '--config', str(tiny_config),
                 '--out', str(out)]
    first = world.launch({'raed_cell': raed_cell}, main='raed_cell')
    world.spin_until(lambda: world.log_contains('iteration 1:'), GRAPH_TIMEOUT_S,
                     'the first iteration')
    pids = {node: int(line.rsplit('pid ', 1)[1].rstrip(')')) for line in world.lines
            for node in launcher.NODES if f'started {node} (pid ' in line}
    # Freeze the simulator so the stop surely comes with a batch out, then stop raed cell.
    os.kill(pids['simulator_node'], signal.SIGSTOP)
    try:
        first.processes['raed_cell'].send_signal(signal.SIGTERM)
        world.spin_until(lambda: world.log_contains('writing a checkpoint'), 120,
                         'aurora_node to checkpoint')
    finally:
        os.kill(pids['simulator_node'], signal.SIGCONT)
    world.spin_until(lambda: first.processes['raed_cell'].poll() is not None, 120,
                     'raed cell to stop')
    assert first.processes['raed_cell'].returncode == 130
    assert (out / 'checkpoint.pt').is_file() and not (out / 'summary.json').exists()
    for pid in pids.values():
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)

    second = world.launch({'raed_cell': raed_cell + ['--resume']}, main='raed_cell')
    world.spin_until(lambda: second.processes['raed_cell'].poll() is not None,
                     GRAPH_TIMEOUT_S, 'the resumed run to finish')
    assert second.processes['raed_cell'].returncode == 0, '\n'.join(world.lines[-60:])
    assert_same_collection(out, inprocess)
    assert injector.episodes >= TINY['aurora.batch_size']
    assert world.log_contains('has a publisher that is not a cell node (simulator_node or '
                              'episode_bridge_node): /junk_injector')
    for reason in ('dropped observation: Image is 39x40',
                   "dropped observation: Image encoding 'rgb8'",
                   'dropped observation: unknown episode id',
                   'dropped observation: duplicate result',
                   'dropped ground truth: ground truth cloud: fields'):
        assert world.log_contains(reason), (
            f'{reason!r} not logged; what was dropped:\n'
            + '\n'.join(line for line in world.lines if 'dropped' in line)[-4000:])
