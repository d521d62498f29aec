"""
The paper's representation learners: one class per method, one training loop.

The four methods of the paper differ only in the encoder's input, the latent
they read from the encoder and the penalty P of the loss (Sec. 3). Each is a
subclass of :class:`NetworkRepresentation` (which holds Table 4's training) that
says just that, and each implements :class:`raed_ros.models.Representation`:

* :class:`AutoEncoder`, ``ae``: image x -> z -> image, loss Eq. 1 (the BD comes
  from the observation);
* :class:`RAED`, ``raed``: controller a -> z -> predicted image, loss C of Eq. 2;
* :class:`RAEDKLPenalty`, ``raed-kl`` (RAED-KLPENALTY): the encoder outputs a mean
  and a log-variance, z is sampled in training, loss C + KL; the BD is sampled
  from N(mean, variance) too (Sec. 3, 4.4), with a draw keyed by (seed, the
  controller, the encoding round) so it is reproducible; ``training.kl_bd: mean``
  gives the mean instead;
* :class:`RAEDLinPenalty`, ``raed-lin`` (RAED-LINPENALTY): loss C + ||z||^2.

:data:`raed_ros.models.registry.LEARNERS` maps the method names of a run config
to these classes (and to any learner a plugin registers).
"""

import dataclasses
import os
import pathlib
import time

import numpy as np
from raed_ros import paper
from raed_ros.models import architectures
from raed_ros.models import training
from raed_ros.models.registry import LEARNERS
from raed_ros.models.training_config import autocast_dtype, resolve_device
from raed_ros.models.training_config import torch_threads, TrainingConfig
import torch

FORMAT = 'raed_ros.models.representation/1'
# RAED-KLPENALTY's BD draws come from their own stream of the seed, apart from the
# generator of initialisation, splits and shuffles (so those stay as they were).
KL_BD_STREAM = 0x4B4C4244
# Rounding of a renderer may leave a pixel a hair outside [0, 1]; such values are
# clipped, anything further out is an error.
PIXEL_SLACK = 1e-5
TRAINING_PROGRESS_S = 30.0   # a fit says where it is this often (training_progress)


class NetworkRepresentation:
    """
    An encoder-decoder trained as Table 4 prescribes; subclasses pick the method.

    A subclass sets :attr:`method` and :attr:`uses_controllers`, builds its
    networks in :meth:`_networks` and, when its latent is not the encoder's
    output, overrides :meth:`_latent`.
    """

    method = None            # the run config's name of the method
    uses_controllers = True  # the encoder reads controllers (RAED) or images (AE)

    def __init__(self, scenario='air_hockey', config=None, seed=0, architecture=None):
        """
        Build the networks for ``scenario`` from ``seed`` (untrained).

        ``architecture`` replaces the scenario's table (Table 2 / 3) by another
        :class:`~raed_ros.models.architectures.Architecture`; small tables keep
        tests fast. It is saved with the weights.
        """
        if self.method is None:
            raise TypeError('NetworkRepresentation is abstract; build a method with '
                            f'make_representation (one of {tuple(LEARNERS)})')
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f'seed: must be a non-negative integer, got {seed!r}')
        self.scenario = scenario
        self.architecture = architectures.architecture(scenario)
        if architecture is not None:
            if not isinstance(architecture, architectures.Architecture):
                raise ValueError('architecture: expected an Architecture, got '
                                 f'{type(architecture).__name__}')
            self.architecture = architecture
        self.config = TrainingConfig() if config is None else config
        if not isinstance(self.config, TrainingConfig):
            raise ValueError(f'config: expected a TrainingConfig, got {type(config).__name__}')
        self.seed = int(seed)
        self.device = resolve_device(self.config)
        self.fits = 0
        # Called with a line of progress every TRAINING_PROGRESS_S of a fit (None: quiet);
        # a fit of Table 4 can run thousands of epochs (the runner sets it).
        self.training_progress = None
        # One numpy Generator drives everything random: weight initialisation, the
        # split, the shuffling and (through a seeded torch.Generator) KL sampling.
        self._rng = np.random.default_rng(self.seed)
        self._build(training.seed_from(self._rng))
        self._noise = torch.Generator(device=self.device)
        self._noise.manual_seed(training.seed_from(self._rng))

    # --- construction -----------------------------------------------------------
    def _build(self, init_seed):
        with training.seeded_torch(init_seed):
            encoder, decoder = self._networks(self.architecture)
        self.encoder = encoder.to(self.device)
        self.decoder = decoder.to(self.device)
        if self.config.fast_path:
            # Only the 4-D convolution weights change layout; linear layers are untouched.
            self.encoder.to(memory_format=torch.channels_last)
            self.decoder.to(memory_format=torch.channels_last)
            self.decoder.gemm_output_layer = True
        self.optimizer = torch.optim.Adam(
            list(self.encoder.parameters()) + list(self.decoder.parameters()),
            lr=self.config.learning_rate, betas=tuple(self.config.adam_betas))
        self.micro_batch = self._micro_batch()

    def _micro_batch(self):
        """Return the samples per forward / backward part of a training batch."""
        config = self.config
        if config.micro_batch is not None:
            return min(config.micro_batch, config.batch_size)
        if not config.fast_path or self.device.type != 'cpu':
            return config.batch_size     # a GPU wants the whole batch at once
        return training.micro_batch_size(config.batch_size, self._widest_output_bytes())

    @torch.no_grad()
    def _widest_output_bytes(self):
        """Return the float32 bytes per sample of the networks' widest layer output."""
        widest = [0]

        def hook(module, inputs, output):
            widest[0] = max(widest[0], output[0].numel() * 4)

        modules = [module for network in (self.encoder, self.decoder)
                   for module in network.modules() if not list(module.children())]
        handles = [module.register_forward_hook(hook) for module in modules]
        try:
            if self.uses_controllers:
                inputs = torch.zeros(1, self.architecture.controller_dim, device=self.device)
            else:
                inputs = torch.zeros((1, 1) + paper.OBSERVATION_SHAPE, device=self.device)
            self.encoder.eval()
            z, _ = self._latent(inputs, sample=False)
            self.decoder.eval()
            self.decoder(z)
        finally:
            for handle in handles:
                handle.remove()
        return widest[0]

    def _networks(self, architecture):
        """Return the untrained ``(encoder, decoder)`` of this method."""
        raise NotImplementedError

    # --- inputs -------------------------------------------------------------------
    def _check(self, controllers, observations, need_observations):
        n = None
        if controllers is not None or self.uses_controllers:
            controllers = _as_array('controllers', controllers, 2)
            dim = self.architecture.controller_dim
            if controllers.shape[1] != dim:
                raise ValueError(f'controllers: expected {dim} parameters per controller '
                                 f'({self.scenario}), got shape {controllers.shape}')
            n = len(controllers)
        if observations is not None or need_observations:
            observations = _as_array('observations', observations, 3)
            if observations.shape[1:] != paper.OBSERVATION_SHAPE:
                raise ValueError(f'observations: expected images of shape '
                                 f'{paper.OBSERVATION_SHAPE}, got {observations.shape[1:]}')
            if observations.size and (observations.min() < -PIXEL_SLACK
                                      or observations.max() > 1 + PIXEL_SLACK):
                raise ValueError('observations: pixel values must be in [0, 1]')
            observations = np.clip(observations, 0.0, 1.0)
            if n is not None and len(observations) != n:
                raise ValueError(f'observations: {len(observations)} images for {n} '
                                 'controllers')
        return controllers, observations

    def _images(self, observations):
        images = torch.as_tensor(observations, device=self.device)[:, None]
        if self.config.fast_path:
            images = images.contiguous(memory_format=torch.channels_last)
        return images

    # --- forward --------------------------------------------------------------------
    def _latent(self, inputs, sample):
        """
        Return ``(z, penalty per sample or None)`` for a batch of encoder inputs.

        ``sample`` is True while training (a stochastic latent draws z then).
        """
        return self.encoder(inputs), None

    def _losses(self, inputs, targets, sample):
        """Return per-sample ``(loss C + w P, error C)``."""
        z, penalty = self._latent(inputs, sample)
        error = training.reconstruction_error(self.decoder(z), targets)
        if penalty is None:
            return error, error
        return error + self.config.penalty_weight * penalty, error

    # --- training -------------------------------------------------------------------
    def fit(self, controllers, observations):
        """
        Train on a data set as Table 4 prescribes and return a :class:`TrainReport`.

        ``controllers`` (N, D) and ``observations`` (N, 40, 40) in [0, 1]; the AE
        learns from the observations, the RAED variants from the controllers, both
        against the observations. Warm start (the default) continues from the last fit.
        """
        controllers, observations = self._check(controllers, observations, True)
        if len(observations) < 2:
            raise ValueError('observations: need at least 2 samples to train')
        with torch_threads(self.config.threads):
            return self._fit(controllers, observations)

    def _fit(self, controllers, observations):
        started = time.perf_counter()
        config = self.config
        fresh = not self.fits or not config.warm_start
        if self.fits and not config.warm_start:
            self._build(training.seed_from(self._rng))
        train_idx, val_idx = training.split_indices(
            len(observations), config.validation_fraction, config.max_train_samples, self._rng)
        if fresh and config.init_output_bias:
            self._init_output_bias(observations[train_idx])
        images = self._images(observations)
        inputs = (torch.as_tensor(controllers, device=self.device) if self.uses_controllers
                  else images)
        dtype = autocast_dtype(config, self.device)
        val_tensor = torch.as_tensor(val_idx, device=self.device)
        train_losses, val_losses, epoch_seconds = [], [], []
        stopped = False
        said = started
        for epoch in range(config.max_epochs):
            epoch_start = time.perf_counter()
            order = torch.as_tensor(self._rng.permutation(train_idx), device=self.device)
            train_losses.append(self._train_epoch(inputs, images, order, dtype))
            val_losses.append(self._validation_error(inputs, images, val_tensor, dtype))
            epoch_seconds.append(time.perf_counter() - epoch_start)
            if self.training_progress is not None and \
                    time.perf_counter() - said >= TRAINING_PROGRESS_S:
                said = time.perf_counter()
                self.training_progress(
                    f'training: epoch {epoch + 1}/{config.max_epochs}, train loss '
                    f'{train_losses[-1]:.4g}, validation error {val_losses[-1]:.4g}, '
                    f'{epoch_seconds[-1]:.2f} s an epoch of {len(train_idx)} samples '
                    f'(early stopping: {"on" if config.early_stopping else "off"})')
            if config.early_stopping and training.should_stop(
                    train_losses, val_losses, config.early_stopping_window):
                stopped = True
                break
        self.fits += 1
        return training.TrainReport(
            epochs=len(train_losses), train_loss=train_losses[-1], val_loss=val_losses[-1],
            stopped_early=stopped, seconds=time.perf_counter() - started,
            n_train=len(train_idx), n_val=len(val_idx), train_losses=tuple(train_losses),
            val_losses=tuple(val_losses), device=str(self.device),
            dtype='float32' if dtype is None else str(dtype).replace('torch.', ''),
            epoch_seconds=tuple(epoch_seconds))

    @torch.no_grad()
    def _init_output_bias(self, observations):
        """Start the decoder at the mean pixel (see ``TrainingConfig.init_output_bias``)."""
        mean = float(np.clip(observations.mean(dtype=np.float64), 1e-3, 1.0 - 1e-3))
        self.decoder.layers[-1].bias.fill_(float(np.log(mean / (1.0 - mean))))

    def _train_epoch(self, inputs, images, order, dtype):
        self.encoder.train()
        self.decoder.train()
        total = torch.zeros((), device=self.device)
        for idx in training.batches(order, self.config.batch_size):
            self.optimizer.zero_grad(set_to_none=True)
            # The batch's mean loss, its gradient summed over parts (one part: the
            # whole batch, as the paper's code would run it).
            for part in training.batches(idx, self.micro_batch):
                with torch.autocast(self.device.type, dtype=dtype or torch.bfloat16,
                                    enabled=dtype is not None):
                    loss, _ = self._losses(inputs[part], images[part], sample=True)
                (loss.mean() if len(part) == len(idx) else loss.sum() / len(idx)).backward()
                total += loss.detach().sum()
            self.optimizer.step()
        return float(total) / len(order)

    @torch.no_grad()
    def _validation_error(self, inputs, images, val_idx, dtype):
        if len(val_idx) == 0:
            return float('nan')
        self.encoder.eval()
        self.decoder.eval()
        total = torch.zeros((), device=self.device)
        for idx in training.batches(val_idx, self.config.inference_chunk):
            with torch.autocast(self.device.type, dtype=dtype or torch.bfloat16,
                                enabled=dtype is not None):
                _, error = self._losses(inputs[idx], images[idx], sample=False)
            total += error.sum()
        return float(total) / len(val_idx)

    # --- inference ------------------------------------------------------------------
    def _run(self, controllers, observations, output):
        controllers, observations = self._check(controllers, observations,
                                                not self.uses_controllers)
        with torch_threads(self.config.threads), torch.no_grad():
            return self._infer(controllers, observations, output), controllers

    def _infer(self, controllers, observations, output):
        """
        Return, chunk by chunk, the ``latent`` z, the ``decoded`` D(z) or the raw ``encoder``.

        Eval mode, float32, fixed chunks of ``inference_chunk``, so a sample's
        output never depends on the other samples passed with it.
        """
        source = controllers if self.uses_controllers else observations
        self.encoder.eval()
        self.decoder.eval()
        outputs = []
        for start in range(0, len(source), self.config.inference_chunk):
            chunk = source[start:start + self.config.inference_chunk]
            inputs = (torch.as_tensor(chunk, device=self.device) if self.uses_controllers
                      else self._images(chunk))
            if output == 'encoder':
                outputs.append(self.encoder(inputs).float().cpu())
                continue
            z, _ = self._latent(inputs, sample=False)
            outputs.append((self.decoder(z)[:, 0] if output == 'decoded' else z).float().cpu())
        if not outputs:
            width = architectures.LATENT_DIM * (2 if output == 'encoder' else 1)
            shape = (0,) + (paper.OBSERVATION_SHAPE if output == 'decoded' else (width,))
            return np.zeros(shape, np.float32)
        return torch.cat(outputs).numpy()

    def encode(self, controllers, observations):
        """
        Return the BDs, (N, 2) float32: E(x) for the AE, E(a) for RAED.

        Deterministic: eval mode, float32, fixed chunks of ``inference_chunk``.
        """
        return self._run(controllers, observations, 'latent')[0]

    def predict(self, controllers, observations):
        """Return D(E(.)), (N, 40, 40) float32 in [0, 1]: reconstructions or predictions."""
        return self._run(controllers, observations, 'decoded')[0]

    # --- persistence ----------------------------------------------------------------
    def state_dict(self):
        """Return weights, Adam state, RNG states and identity, for checkpoints."""
        return {
            'format': FORMAT,
            'method': self.method,
            'scenario': self.scenario,
            'seed': self.seed,
            'architecture': dataclasses.asdict(self.architecture),
            'config': dataclasses.asdict(self.config),
            'fits': self.fits,
            'encoder': _cpu(self.encoder.state_dict()),
            'decoder': _cpu(self.decoder.state_dict()),
            # A snapshot: later training must not change a checkpoint taken now.
            'optimizer': _snapshot(self.optimizer.state_dict()),
            'rng': self._rng.bit_generator.state,
            'noise_rng': self._noise.get_state().clone(),
        }

    def load_state_dict(self, state):
        """Restore :meth:`state_dict`; another method, scenario or architecture is an error."""
        if not isinstance(state, dict) or state.get('format') != FORMAT:
            raise ValueError(f'state: not a raed_ros representation (format {FORMAT!r})')
        for key in ('method', 'scenario'):
            if state[key] != getattr(self, key):
                raise ValueError(f'state: {key} is {state[key]!r} but this representation '
                                 f'is {getattr(self, key)!r}')
        if _plain(state['architecture']) != _plain(dataclasses.asdict(self.architecture)):
            raise ValueError(f'state: saved architecture {state["architecture"]} differs from '
                             f'this one, {dataclasses.asdict(self.architecture)}')
        try:
            self.encoder.load_state_dict(state['encoder'])
            self.decoder.load_state_dict(state['decoder'])
            self.optimizer.load_state_dict(state['optimizer'])
        except (RuntimeError, KeyError, ValueError) as error:
            raise ValueError(f'state: weights do not fit the {self.method} network: '
                             f'{error}') from error
        self.fits = int(state['fits'])
        # The seed keys RAED-KLPENALTY's BD draws: the restored learner draws as the saved one.
        self.seed = int(state['seed'])
        self._rng.bit_generator.state = state['rng']
        try:
            self._noise.set_state(state['noise_rng'])
        except RuntimeError:
            # Saved on another device kind (CPU and CUDA generators differ): KL sampling
            # continues from a seed drawn from the restored numpy Generator instead.
            self._noise.manual_seed(training.seed_from(self._rng))

    def save(self, path):
        """Write :meth:`state_dict` to ``path`` atomically (temp file + rename)."""
        path = pathlib.Path(path)
        tmp = path.with_name(path.name + '.tmp')
        torch.save(self.state_dict(), tmp)
        os.replace(tmp, path)

    def precision(self, last_fit=None):
        """
        Return how the network computes: device, dtype, threads, micro-batch (summary.json).

        The dtype is the one the last fit reported (the fast path picks bfloat16
        by itself on AMX / AVX512-BF16 CPUs and CUDA), or the one it would pick
        when the learner never trained. The optional part of the protocol
        (:func:`raed_ros.models.protocol.precision`).
        """
        dtype = getattr(last_fit, 'dtype', None)
        if dtype is None:
            chosen = autocast_dtype(self.config, self.device)
            dtype = 'float32' if chosen is None else str(chosen).replace('torch.', '')
        return {'device': str(self.device), 'dtype': dtype,
                'threads': int(self.config.threads or torch.get_num_threads()),
                'micro_batch': int(self.micro_batch)}

    @classmethod
    def load(cls, path, device=None):
        """
        Read a file written by :meth:`save`; ``device`` overrides the saved setting.

        Returns an instance of the saved method's class (called on this base
        class, any method; on a subclass, that method only).
        """
        state = torch.load(path, map_location='cpu', weights_only=True)
        if not isinstance(state, dict) or state.get('format') != FORMAT:
            raise ValueError(f'{path}: not a raed_ros representation file')
        learner = LEARNERS.get(state.get('method'))
        if not (isinstance(learner, type) and issubclass(learner, cls)):
            raise ValueError(f'{path}: holds a {state.get("method")!r} representation, '
                             f'not a {cls.__name__}')
        values = dict(state['config'])
        known = {field.name for field in dataclasses.fields(TrainingConfig)}
        if set(values) - known:
            raise ValueError(f'{path}: unknown training settings {sorted(set(values) - known)} '
                             '(written by another version of raed_ros)')
        if device is not None:
            values['device'] = device
        rep = learner(state['scenario'], TrainingConfig(**values), state['seed'],
                      architectures.from_dict(state['architecture']))
        rep.load_state_dict(state)
        return rep


class AutoEncoder(NetworkRepresentation):
    """AE: the encoder reads the observation (Eq. 1); Table 2 / 3's AE rows."""

    method = 'ae'
    uses_controllers = False

    def _networks(self, architecture):
        return architectures.image_networks(architecture)


class RAED(NetworkRepresentation):
    """RAED: the encoder reads the controller, the decoder predicts the image (Eq. 2)."""

    method = 'raed'

    def _networks(self, architecture):
        return architectures.controller_networks(architecture)


class RAEDLinPenalty(RAED):
    """RAED-LINPENALTY: RAED with P = ||z||^2 added to the loss (Sec. 3)."""

    method = 'raed-lin'

    def _latent(self, inputs, sample):
        z = self.encoder(inputs)
        return z, training.linear_penalty(z)


class RAEDKLPenalty(RAED):
    """
    RAED-KLPENALTY: a Gaussian latent N(mean, variance) and P = KL to N(0, I) (Sec. 3).

    The BD is a sample of that Gaussian, as the paper has it (Sec. 3, 4.4: the
    method's collapse comes from "a greater dispersion in the learned
    representations when these are sampled from the Encoder"). The draw is keyed
    by (seed, the controller's float32 bits, the encoding round = the number of
    fits so far), so a member's BD is reproducible, independent of batching, and
    redrawn at every re-encoding after a training. ``training.kl_bd: mean`` makes
    the BD the mean (for comparison). Predictions decode the mean.
    """

    method = 'raed-kl'

    def _networks(self, architecture):
        return architectures.controller_networks(architecture,
                                                 outputs=2 * architectures.LATENT_DIM)

    def _latent(self, inputs, sample):
        mean, log_variance = self.encoder(inputs).float().chunk(2, dim=1)
        z = mean
        if sample:
            noise = torch.randn(mean.shape, generator=self._noise, device=self.device)
            z = mean + (0.5 * log_variance).exp() * noise
        return z, training.kl_penalty(mean, log_variance)

    def encode_distribution(self, controllers, observations=None):
        """Return ``(mean, standard deviation)`` of each controller's latent, (N, 2) each."""
        out, _ = self._run(controllers, observations, 'encoder')
        mean, log_variance = np.split(out, 2, axis=1)
        return mean, np.exp(np.float32(0.5) * log_variance)

    def encode(self, controllers, observations):
        """
        Return the BDs, (N, 2) float32: a draw from N(mean, variance) of each controller.

        With ``training.kl_bd: mean``, the mean (deterministic, as the other methods).
        """
        if self.config.kl_bd == 'mean':
            return super().encode(controllers, observations)
        out, controllers = self._run(controllers, observations, 'encoder')
        mean, log_variance = np.split(out, 2, axis=1)
        noise = kl_bd_noise(self.seed, self.fits, controllers)
        return (mean + np.exp(np.float32(0.5) * log_variance) * noise).astype(np.float32)


def kl_bd_noise(seed, encoding_round, controllers):
    """
    Return standard normal noise, (N, 2) float32, one draw per controller.

    Row i is a pure function of (``seed``, ``encoding_round``, the float32 bits of
    ``controllers[i]``): the same member gets the same draw within a round, whatever
    else is encoded with it, and a new one in the next round.
    """
    words = np.ascontiguousarray(controllers, dtype=np.float32).view(np.uint32)
    noise = np.empty((len(words), architectures.LATENT_DIM), np.float32)
    for row, key in enumerate(words.tolist()):
        rng = np.random.default_rng([int(seed), KL_BD_STREAM, int(encoding_round), *key])
        noise[row] = rng.standard_normal(architectures.LATENT_DIM)
    return noise


def _as_array(name, value, ndim):
    if value is None:
        raise ValueError(f'{name}: required')
    try:
        array = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError) as error:
        raise ValueError(f'{name}: not numeric: {error}') from error
    if array.ndim != ndim:
        raise ValueError(f'{name}: expected {ndim} dimensions, got shape {array.shape}')
    if not np.isfinite(array).all():
        raise ValueError(f'{name}: contains NaN or infinite values')
    return np.ascontiguousarray(array)


def _cpu(state):
    return {key: value.detach().cpu().contiguous() for key, value in state.items()}


def _snapshot(value):
    """Copy every tensor of a nested state to the CPU, so the state shares no memory."""
    if isinstance(value, torch.Tensor):
        return value.detach().to('cpu', copy=True)
    if isinstance(value, dict):
        return {k: _snapshot(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_snapshot(v) for v in value]
    return value


def _plain(value):
    """Tuples and lists compare equal after a save / load round trip."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
