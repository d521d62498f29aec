"""The Models API: shapes of Tables 2 and 3, save / load, bad inputs, determinism."""

import dataclasses

import numpy as np
import pytest
from raed_ros import config as config_io
from raed_ros import paper
from raed_ros.models import architectures
from raed_ros.models import make_representation, Representation, TrainingConfig
import torch

DIMS = {'object_arrangement': paper.CONTROLLER_DIM_OBJECT_ARRANGEMENT,
        'air_hockey': paper.CONTROLLER_DIM_AIR_HOCKEY}
QUICK = TrainingConfig(max_epochs=2, batch_size=16, device='cpu', threads=1)


def data(scenario, n=24, seed=0):
    """Return random controllers and observations of the right shapes."""
    rng = np.random.default_rng(seed)
    return (rng.random((n, DIMS[scenario]), dtype=np.float32),
            rng.random((n, 40, 40), dtype=np.float32))


def spatial_sizes(module, image):
    """Return the (filters, size) after each convolution of ``module`` for ``image``."""
    sizes = []
    for layer in module.layers:
        image = layer(image)
        if isinstance(layer, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)):
            sizes.append((image.shape[1], image.shape[-1]))
    return sizes


def test_table_2_shapes_close_without_padding():
    encoder, decoder = architectures.build_networks('ae', 'object_arrangement')
    assert spatial_sizes(encoder, torch.zeros(1, 1, 40, 40)) == [(2, 32), (4, 13), (6, 7),
                                                                 (2, 1)]
    assert spatial_sizes(decoder, torch.zeros(1, 2, 1, 1)) == [(6, 7), (4, 13), (2, 32),
                                                               (1, 40)]
    encoder, decoder = architectures.build_networks('raed', 'object_arrangement')
    widths = [m.out_features for m in encoder.layers if isinstance(m, torch.nn.Linear)]
    assert widths == [10, 20, 2] and encoder.layers[0].in_features == 8
    assert [s for _, s in spatial_sizes(decoder, torch.zeros(1, 2, 1, 1))] == [
        3, 5, 12, 16, 35, 40]


def test_table_3_shapes_close_without_padding():
    encoder, decoder = architectures.build_networks('ae', 'air_hockey')
    assert spatial_sizes(encoder, torch.zeros(1, 1, 40, 40)) == [
        (10, 35), (10, 16), (20, 12), (20, 5), (30, 3), (2, 1)]
    assert [s for _, s in spatial_sizes(decoder, torch.zeros(1, 2, 1, 1))] == [
        3, 5, 12, 16, 35, 40]
    encoder, decoder = architectures.build_networks('raed-kl', 'air_hockey')
    widths = [m.out_features for m in encoder.layers if isinstance(m, torch.nn.Linear)]
    assert widths == [20, 30, 40, 40, 30, 20, 4] and encoder.layers[0].in_features == 4
    assert spatial_sizes(decoder, torch.zeros(1, 2, 1, 1)) == [
        (10, 2), (10, 4), (20, 6), (20, 8), (30, 10), (40, 12), (60, 16), (60, 35), (1, 40)]


def test_a_table_that_does_not_close_is_an_error():
    with pytest.raises(ValueError, match='ae_encoder'):
        architectures._conv_stack(((2, 9, 1), (4, 8, 1)), 1, False, 'ae_encoder')


@pytest.mark.parametrize('method', paper.METHODS)
def test_every_method_trains_encodes_predicts_and_round_trips(method, tmp_path):
    controllers, observations = data('object_arrangement')
    rep = make_representation(method, 'object_arrangement', QUICK, seed=3)
    report = rep.fit(controllers, observations)
    assert report.epochs == 2 and len(report.train_losses) == 2
    assert report.n_train + report.n_val == 24 and report.n_val == 5
    bds = rep.encode(controllers, observations)
    pred = rep.predict(controllers, observations)
    assert bds.shape == (24, 2) and bds.dtype == np.float32
    assert pred.shape == (24, 40, 40) and pred.min() >= 0 and pred.max() <= 1
    rep.save(tmp_path / 'model.pt')
    loaded = Representation.load(tmp_path / 'model.pt')
    assert loaded.method == method and loaded.fits == 1
    np.testing.assert_array_equal(loaded.encode(controllers, observations), bds)
    np.testing.assert_array_equal(loaded.predict(controllers, observations), pred)


def test_same_seed_same_data_gives_bitwise_same_bds_and_continues_alike():
    controllers, observations = data('object_arrangement', n=40)
    runs = []
    for _ in range(2):
        rep = make_representation('raed-kl', 'object_arrangement', QUICK, seed=11)
        rep.fit(controllers, observations)
        runs.append(rep)
    np.testing.assert_array_equal(runs[0].encode(controllers, None),
                                  runs[1].encode(controllers, None))
    other = make_representation('raed-kl', 'object_arrangement', QUICK, seed=12)
    other.fit(controllers, observations)
    assert not np.array_equal(other.encode(controllers, None), runs[0].encode(controllers, None))
    # A restored checkpoint continues exactly as the original (weights, Adam, RNGs).
    restored = make_representation('raed-kl', 'object_arrangement', QUICK, seed=0)
    restored.load_state_dict(runs[0].state_dict())
    a, b = runs[0].fit(controllers, observations), restored.fit(controllers, observations)
    assert a.train_losses == b.train_losses
    np.testing.assert_array_equal(runs[0].encode(controllers, None),
                                  restored.encode(controllers, None))


def test_encode_does_not_depend_on_the_other_samples():
    controllers, observations = data('air_hockey', n=30)
    for method in ('ae', 'raed'):
        rep = make_representation(method, 'air_hockey', dataclasses.replace(
            QUICK, inference_chunk=7), seed=0)
        full = rep.encode(controllers, observations)
        np.testing.assert_array_equal(rep.encode(controllers[5:9], observations[5:9]),
                                      full[5:9])


def test_loading_another_architecture_is_a_clear_error(tmp_path):
    rep = make_representation('raed', 'air_hockey', QUICK)
    with pytest.raises(ValueError, match='scenario'):
        make_representation('raed', 'object_arrangement', QUICK).load_state_dict(
            rep.state_dict())
    with pytest.raises(ValueError, match='method'):
        make_representation('ae', 'air_hockey', QUICK).load_state_dict(rep.state_dict())
    state = rep.state_dict()
    state['architecture']['raed_encoder'] = [20, 2]
    with pytest.raises(ValueError, match='architecture'):
        rep.load_state_dict(state)
    torch.save({'weights': torch.zeros(3)}, tmp_path / 'other.pt')
    with pytest.raises(ValueError, match='not a raed_ros representation'):
        Representation.load(tmp_path / 'other.pt')


@pytest.mark.parametrize('method', ['ae', 'raed'])
def test_bad_inputs_raise_value_errors_naming_the_field(method):
    controllers, observations = data('air_hockey', n=8)
    rep = make_representation(method, 'air_hockey', QUICK)
    bad_nan = observations.copy()
    bad_nan[2, 3, 4] = np.nan
    cases = [
        ((controllers, observations[:, :39, :]), 'observations.*shape'),
        ((controllers, bad_nan), 'observations.*NaN'),
        ((controllers, observations * 2), r'observations.*\[0, 1\]'),
        ((controllers[:, :3], observations), 'controllers.*4 parameters'),
        ((controllers[:5], observations), 'observations.*5 controllers'),
    ]
    bad_a = controllers.copy()
    bad_a[0, 0] = np.inf
    cases.append(((bad_a, observations), 'controllers.*NaN'))
    for args, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            rep.fit(*args)
        with pytest.raises(ValueError, match=pattern):
            rep.encode(*args)


def test_training_config_is_a_ros_parameter_section():
    config = TrainingConfig()
    assert (config.batch_size, config.learning_rate, config.adam_betas, config.max_epochs) == (
        256, 1e-4, (0.9, 0.999), 5000)
    assert config.validation_fraction == pytest.approx(0.2)
    flat = config_io.to_parameters(config)
    rebuilt = config_io.build_dataclass(TrainingConfig, flat)
    assert rebuilt == config
    with pytest.raises(ValueError, match='training.batch_size'):
        TrainingConfig(batch_size=0)
    with pytest.raises(ValueError, match='training.device'):
        TrainingConfig(device='tpu')
    with pytest.raises(ValueError, match='training.validation_fraction'):
        TrainingConfig(validation_fraction=1.0)
    with pytest.raises(ValueError, match='method'):
        make_representation('vae', 'air_hockey')
    with pytest.raises(ValueError, match='scenario'):
        make_representation('ae', 'kitchen')


def test_prediction_figure_shows_thresholded_prediction_next_to_observation(tmp_path):
    from matplotlib import pyplot
    from raed_ros.models import figures
    prediction = np.full((40, 40), 0.4, np.float32)
    prediction[10:20, 10:20] = 0.6
    observation = np.zeros((40, 40), np.float32)
    observation[0, 0] = 1.0
    picture = figures.side_by_side(prediction, observation)
    assert picture.shape == (40, 82)
    assert picture[15, 15] == 255 and picture[0, 0] == 0      # 0.6 -> 1, 0.4 -> 0
    assert picture[0, 42] == 255 and picture[1, 43] == 0      # the observation, unchanged
    path = figures.save_prediction_png(tmp_path / 'fig' / 'pred.png', prediction, observation,
                                       scale=2)
    image = pyplot.imread(path)
    assert image.shape[:2] == (80, 164)
    with pytest.raises(ValueError, match='prediction'):
        figures.side_by_side(prediction[:30], observation)
