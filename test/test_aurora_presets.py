"""The config presets: paper_* are Table 1 exactly, cpu_* load and reduce it."""

import pathlib

import pytest

from raed_ros import paper, run_config
from raed_ros.cell.config import AIR_HOCKEY_SERVO_GAIN, CellConfig

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config'


@pytest.mark.parametrize('scenario, iterations', [
    ('object_arrangement', paper.ITERATIONS_OBJECT_ARRANGEMENT),
    ('air_hockey', paper.ITERATIONS_AIR_HOCKEY)])
def test_paper_presets_are_table_1(scenario, iterations):
    config = run_config.load(CONFIG / f'paper_{scenario}.yaml')
    aurora = config.aurora
    assert config.scenario == scenario
    assert aurora.resolved_iterations(scenario) == iterations
    assert aurora.target_size == paper.COLLECTION_TARGET_SIZE
    assert aurora.batch_size == paper.BATCH_SIZE_CONTROLLERS
    assert (aurora.first_training_iteration, aurora.training_frequency) == (
        paper.FIRST_TRAINING_ITERATION, paper.TRAINING_FREQUENCY)
    assert (aurora.mutation_rate, aurora.crossover_rate) == (paper.MUTATION_RATE,
                                                             paper.CROSSOVER_RATE)
    assert (aurora.eta_mutation, aurora.eta_crossover) == (paper.ETA_MUTATION,
                                                           paper.ETA_CROSSOVER)
    # Table 4 training: no caps.
    assert config.training.max_epochs == paper.MAX_EPOCHS
    assert config.training.max_train_samples is None


@pytest.mark.parametrize('scenario', ['object_arrangement', 'air_hockey'])
def test_cpu_presets_reduce_the_budget_but_keep_the_operators(scenario):
    config = run_config.load(CONFIG / f'cpu_{scenario}.yaml', {'method': 'ae'})
    aurora = config.aurora
    assert config.scenario == scenario and config.method == 'ae'
    assert aurora.resolved_iterations(scenario) < 1000
    assert aurora.target_size < paper.COLLECTION_TARGET_SIZE
    # The size control is as fast relative to the target as the paper's.
    assert aurora.l_alpha * aurora.target_size == pytest.approx(
        5e-6 * paper.COLLECTION_TARGET_SIZE)
    assert aurora.batch_size == paper.BATCH_SIZE_CONTROLLERS
    assert aurora.first_training_iteration == paper.FIRST_TRAINING_ITERATION
    assert config.training.max_train_samples is not None
    # The presets' training is made to learn within its cap (docs/RESULTS.md).
    assert config.training.max_epochs <= 20 and config.training.init_output_bias
    assert aurora.l_rescale_on_training and aurora.l_keep_size_on_training


@pytest.mark.parametrize('name, gain', [
    ('paper_air_hockey', AIR_HOCKEY_SERVO_GAIN), ('cpu_air_hockey', AIR_HOCKEY_SERVO_GAIN),
    ('default', AIR_HOCKEY_SERVO_GAIN), ('paper_object_arrangement', CellConfig().servo_gain),
    ('cpu_object_arrangement', CellConfig().servo_gain)])
def test_presets_use_their_scenarios_servo_gain(name, gain):
    # docs/CELL.md: 0.3 for air hockey (the calibration), 5 for the 5 s stages.
    config = run_config.load(CONFIG / f'{name}.yaml')
    assert config.cell.servo_gain == gain
    assert (gain == AIR_HOCKEY_SERVO_GAIN) == (config.scenario == 'air_hockey')


def test_overrides_read_exponent_floats_as_ros_does(tmp_path):
    # PyYAML (YAML 1.1) reads 2e-4 as a string; ROS 2 parameter files read a number.
    from raed_ros import config as config_io
    overrides = config_io.parse_overrides(['aurora.l_alpha=2e-4', 'aurora.iterations=20'])
    assert overrides == {'aurora.l_alpha': '2e-4', 'aurora.iterations': 20}
    preset = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'cpu_air_hockey.yaml'
    loaded = run_config.load(preset, overrides)
    assert loaded.aurora.l_alpha == 2e-4 and loaded.aurora.iterations == 20
    # A float field still refuses what is no number, naming the key.
    with pytest.raises(ValueError, match='l_alpha: expected float'):
        run_config.load(preset, {'aurora.l_alpha': '2e-4x'})
    with pytest.raises(ValueError, match='expected KEY=VALUE'):
        config_io.parse_overrides(['aurora.l_alpha'])
