"""
A learner and a distraction kind of one's own, each one module and one registration.

This file is the plugin (``RAED_PLUGINS=test_extensions``, docs/DESIGN.md
"Where to change what"): :func:`register` adds a numpy-only PCA learner and a
"gust" distraction kind, and nothing in raed_ros knows their names. ``raed run``
(in-process) and ``raed cell`` (the ROS graph, every node a process of its own,
the simulator's workers too) must then build the same collection with them, as
they do with the paper's.
"""

import os
import pathlib
import sys
import types

import numpy as np
import pytest
from raed_ros import plugins

TOY_METHOD = 'toy-pca'
TOY_KIND = 'toy-gust'
TOY_CODE = 7                 # the kind's stored code: any unused one
GUST_MAX_FORCE = 3.0
HERE = pathlib.Path(__file__).resolve().parent
TINY = {'scenario': 'air_hockey', 'method': TOY_METHOD, 'distraction_kind': TOY_KIND,
        'stochasticity': 0.5, 'seed': 4, 'aurora.iterations': 3, 'aurora.batch_size': 16,
        'aurora.first_training_iteration': 2, 'aurora.training_frequency': 2,
        'aurora.metrics_every': 1, 'aurora.figures': False}
COMPARED = ('controllers', 'bds', 'observations', 'episode_ids', 'distractions',
            'final_positions', 'trajectories')
GRAPH_TIMEOUT_S = 240.0
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture (pytest only; a list here)


class ToyPCA:
    """The controllers' two principal axes: a learner with no torch and no network."""

    def __init__(self, scenario, config=None, seed=0):
        """Start from a seeded random projection (the BDs before the first fit)."""
        from raed_ros.cell import scenario_spec
        self.scenario, self.seed, self.fits = scenario, int(seed), 0
        dim = scenario_spec(scenario).controller_dim
        self.mean = np.full(dim, 0.5)
        self.axes = np.random.default_rng(self.seed).standard_normal((dim, 2))
        self.image = np.zeros((40, 40), np.float32)

    def fit(self, controllers, observations):
        """Take the covariance's two largest eigenvectors (and the mean image)."""
        controllers = np.asarray(controllers, np.float64)
        self.mean = controllers.mean(axis=0)
        values, vectors = np.linalg.eigh(np.cov(controllers, rowvar=False))
        self.axes = vectors[:, ::-1][:, :2].copy()
        self.image = np.asarray(observations, np.float32).mean(axis=0)
        self.fits += 1
        return types.SimpleNamespace(epochs=1, train_loss=float(values[:-2].sum()),
                                     val_loss=float('nan'), stopped_early=False, seconds=0.0)

    def encode(self, controllers, observations):
        """Project each controller on the axes."""
        return ((np.asarray(controllers, np.float64) - self.mean) @ self.axes).astype(np.float32)

    def predict(self, controllers, observations):
        """Expect the mean image everywhere."""
        return np.repeat(self.image[None], len(controllers), axis=0)

    def state_dict(self):
        """Return the arrays and the fit count (numpy: checkpoints take it)."""
        return {'method': TOY_METHOD, 'mean': self.mean.copy(), 'axes': self.axes.copy(),
                'image': self.image.copy(), 'fits': self.fits}

    def load_state_dict(self, state):
        """Restore :meth:`state_dict`."""
        self.mean, self.axes, self.image = state['mean'], state['axes'], state['image']
        self.fits = int(state['fits'])

    def save(self, path):
        """Write an ``.npz`` (no pickle) that names the method, to exactly ``path``."""
        with open(path, 'wb') as stream:
            np.savez(stream, method=np.array(TOY_METHOD), scenario=np.array(self.scenario),
                     seed=np.array(self.seed), **{k: np.asarray(v) for k, v in
                                                  self.state_dict().items() if k != 'method'})

    @classmethod
    def load(cls, path):
        """Read :meth:`save`'s file."""
        with np.load(path, allow_pickle=False) as data:
            learner = cls(str(data['scenario']), seed=int(data['seed']))
            learner.load_state_dict({k: data[k] for k in ('mean', 'axes', 'image', 'fits')})
        return learner


class ToyGust:
    """An air-hockey distraction kind: a gust pushes the non-random puck at the start."""

    @staticmethod
    def draw(rng, spec):
        """Draw the gust's force from the episode's generator."""
        from raed_ros.cell import distraction
        force = distraction.random_force(rng, GUST_MAX_FORCE)
        return distraction.from_force(TOY_KIND, 0, force, spec.object_starts[0], spec)

    @staticmethod
    def apply(world, distraction):
        """Start the puck with the gust's velocity."""
        world.set_object_velocity(0, distraction.velocity)

    @staticmethod
    def check(scenario, distraction, field):
        """Only the puck (object 0) is pushed."""
        if distraction.object_index != 0:
            raise ValueError(f'{field}.object_index: a gust pushes object 0')


def register():
    """Register the learner and the kind (what ``RAED_PLUGINS`` calls in every process)."""
    from raed_ros.cell.kinds import register_kind
    from raed_ros.models import register_learner
    register_learner(TOY_METHOD, ToyPCA)
    register_kind(TOY_KIND, TOY_CODE, ('air_hockey',), ToyGust)


@pytest.fixture
def plugin(monkeypatch):
    """Name this module in RAED_PLUGINS (for us and every child); unregister afterwards."""
    path = os.pathsep.join(filter(None, (str(HERE), os.environ.get('PYTHONPATH'))))
    monkeypatch.setenv('PYTHONPATH', path)
    monkeypatch.setenv(plugins.ENV, __name__)
    yield {'PYTHONPATH': path, plugins.ENV: __name__}
    from raed_ros.cell.kinds import KINDS
    from raed_ros.models import LEARNERS
    monkeypatch.delenv(plugins.ENV)
    LEARNERS.unregister(TOY_METHOD)
    KINDS.unregister(TOY_KIND)


@pytest.fixture
def toy_config(plugin, tmp_path):
    """Write the tiny run config of the toy learner and kind."""
    from raed_ros import run_config
    from raed_ros.aurora.recorder import config_document
    path = tmp_path / 'toy.yaml'
    path.write_text(config_document(run_config.load(None, TINY)))
    return path


def raed_run(config, out):
    """Run ``raed run --method toy-pca`` in this process; return the collection arrays."""
    from raed_ros import cli
    status = cli.main(['run', '--config', str(config), '--method', TOY_METHOD, '--out',
                       str(out), '--quiet'])
    assert status == 0
    with np.load(out / 'collection.npz') as arrays:
        return {name: arrays[name] for name in COMPARED}


def assert_toy_run(out, arrays):
    """Check that the run used the toy learner and kind, and that its files read back."""
    import json

    from raed_ros.cell import kinds
    from raed_ros.models import Representation
    kind = arrays['distractions'][:, 0]
    assert set(kind.tolist()) == {0, TOY_CODE}, kind          # some distracted, by gusts only
    forces = np.hypot(*arrays['distractions'][kind != 0][:, 2:4].T)
    assert forces.max() <= GUST_MAX_FORCE
    assert kinds.name_of(TOY_CODE) == TOY_KIND
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['method'] == TOY_METHOD
    assert summary['precision']['device'] is None             # the protocol's optional part
    model = Representation.load(out / 'model.pt')             # dispatched on the file
    assert isinstance(model, ToyPCA) and model.fits == 1


def test_the_plugin_registers_once_and_its_names_reach_every_registry(
        plugin, tmp_path, monkeypatch):
    from raed_ros.cell import draw_distraction, kinds
    from raed_ros.models import LEARNERS, make_representation, register_learner, Representation
    assert TOY_METHOD in LEARNERS and TOY_KIND in kinds.KINDS     # loaded on first lookup
    assert kinds.kinds_for('air_hockey') == ('puck', TOY_KIND)
    register()                                                   # again: a no-op
    with pytest.raises(ValueError, match="method 'toy-pca' is registered already"):
        register_learner(TOY_METHOD, object)
    drawn = draw_distraction('air_hockey', 1.0, 4, 3, kind=TOY_KIND)
    assert drawn.kind == TOY_KIND and kinds.code_of(drawn.kind) == TOY_CODE
    learner = make_representation(TOY_METHOD, 'air_hockey', seed=2)
    learner.save(tmp_path / 'model.pt')
    assert isinstance(Representation.load(tmp_path / 'model.pt'), ToyPCA)
    monkeypatch.setenv(plugins.ENV, 'no_such_plugin_module')
    with pytest.raises(ValueError, match="RAED_PLUGINS: cannot import plugin 'no_such_plugin"):
        list(LEARNERS)


@pytest.mark.slow
def test_a_plugins_learner_and_kind_run_in_process_and_are_chosen_everywhere(toy_config,
                                                                             tmp_path):
    from raed_ros import run_config
    from raed_ros.bag import analyze
    from raed_ros.experiment import plan
    arrays = raed_run(toy_config, tmp_path / 'run')
    assert_toy_run(tmp_path / 'run', arrays)
    # Every choice of a method reads the registry; the paper's list stays the paper's.
    from raed_ros import paper
    assert TOY_METHOD not in paper.METHODS
    assert plan.parse_methods(f'raed,{TOY_METHOD}') == ('raed', TOY_METHOD)
    assert plan.seed_for(TOY_METHOD, 0.5, 1) == 1
    assert plan.seed_for(TOY_METHOD, 0.5, 1, rule=plan.LEGACY_SEED_RULE) == (
        1 + plan.MAX_REPS * len(paper.METHODS))
    import argparse
    parser = argparse.ArgumentParser()
    analyze.add_arguments(parser)
    assert parser.parse_args(['bag', '--retrain', TOY_METHOD]).retrain == [TOY_METHOD]
    with pytest.raises(ValueError, match="distraction_kind: 'toy-gust' distracts air_hockey"):
        run_config.load(None, dict(TINY, scenario='object_arrangement'))


@pytest.mark.slow
@pytest.mark.ros
def test_raed_cell_builds_the_collection_of_raed_run_with_them(toy_config, plugin, tmp_path,
                                                               ros_world):
    expected = raed_run(toy_config, tmp_path / 'inprocess')
    world = ros_world
    out = tmp_path / 'graph'
    command = [sys.executable, '-m', 'raed_ros.cli', 'cell', '--config', str(toy_config),
               '--out', str(out)]
    graph = world.launch({'raed_cell': command}, main='raed_cell', env=plugin)
    status = graph.wait(GRAPH_TIMEOUT_S)
    assert status == 0, '\n'.join(world.lines[-60:])
    with np.load(out / 'collection.npz') as arrays:
        for name in COMPARED:
            assert np.array_equal(arrays[name], expected[name], equal_nan=True), name
        assert_toy_run(out, {name: arrays[name] for name in COMPARED})
    assert world.log_contains(f'kind {TOY_KIND}')           # the distraction node's choice
