"""
How a representation is trained: Table 4 plus the options the paper leaves open.

:class:`TrainingConfig` is the ``training`` section of a run config, so its fields
are plain ``int`` / ``float`` / ``bool`` / ``str`` / ``Optional`` / ``tuple`` (they
become ROS parameters through :mod:`raed_ros.config`).
"""

import contextlib
import dataclasses
import functools
import pathlib
from typing import Optional

from raed_ros import paper

# torch is imported by the functions that use it, not here: a run config holds this
# section, and reading one (the launcher, ``raed cell``) must not pay torch's import.

# Table 4 says "Validation Set Size (% of total dataset): 80%". Holding out 80% would
# train on a fifth of the collection, the opposite of the usual practice and of a
# network that must describe every controller of the collection; we read the row as
# the training share, so 20% of the samples are the validation set.
DEFAULT_VALIDATION_FRACTION = round(1.0 - paper.VALIDATION_SET_SIZE, 6)

DEVICES = ('auto', 'cpu', 'cuda')
FAST_DTYPES = ('auto', 'bfloat16', 'float32')
KL_BDS = ('sample', 'mean')


@dataclasses.dataclass
class TrainingConfig:
    """Training of AE / RAED; the paper's values by default (Table 4)."""

    batch_size: int = paper.TRAIN_BATCH_SIZE           # Table 4, "Batch Size"
    learning_rate: float = paper.LEARNING_RATE         # Table 4, "Learning Rate"
    adam_betas: tuple[float, float] = paper.ADAM_BETAS  # Table 4, "Adam Betas"
    max_epochs: int = paper.MAX_EPOCHS                 # Table 4, "Maximum Number of ... Epochs"
    early_stopping: bool = True                        # Table 4, "Early Stopping Criterion"
    early_stopping_window: int = paper.EARLY_STOPPING_WINDOW  # Table 4, "... over 5 epochs"
    validation_fraction: float = DEFAULT_VALIDATION_FRACTION  # Table 4 "80%", read as above
    # Weight of the penalty P of Sec. 3 (RAED-KLPENALTY, RAED-LINPENALTY). The paper uses
    # L = C + P, i.e. 1, and leaves other weights open (Sec. 4.4).
    penalty_weight: float = 1.0
    # Continue from the previous fit's weights and Adam state. AURORA (Cully, 2019)
    # trains one network throughout a run, and Table 4's "training loss smaller than at
    # start of training" only discriminates when training does not start from scratch.
    warm_start: bool = True
    max_train_samples: Optional[int] = None   # cap on samples per fit (random subset); None = all
    # Beyond the paper (off = PyTorch's default init, as the paper's PyTorch code would
    # have): before the first fit of a fresh network, set the output layer's bias to the
    # logit of the mean training pixel. With the default init every pixel starts at
    # sigmoid(~0) = 0.5 on images that are mostly 0, and at lr 1e-4 the first hundreds of
    # Adam steps only darken the background (measured on 640 object-arrangement
    # observations, Table 2 AE, 80 steps: loss 357 -> 330 without, 21.0 flat with it; the
    # mean image scores 17). Worth turning on when the epoch budget is cut.
    init_output_bias: bool = False
    device: str = 'auto'                      # 'auto' = CUDA when available, else CPU
    # Fast path: channels-last memory layout for the convolutions and, where the hardware
    # computes bfloat16 natively (CUDA; CPUs with AMX or AVX512-BF16), bfloat16 autocast.
    fast_path: bool = True
    fast_dtype: str = 'auto'                  # 'auto' | 'bfloat16' | 'float32' (forces it)
    # Samples per forward / backward pass inside a batch: the batch's gradient is summed
    # over these parts before Adam's step, so Table 4's batch of 256 is unchanged (up to
    # float rounding). None: the fast path's choice on a CPU, parts whose widest layer
    # output fits the cache (training.micro_batch_size); the whole batch otherwise.
    micro_batch: Optional[int] = None
    # encode / predict work in chunks of this size, in float32 and eval mode, so that a
    # sample's BD never depends on which other samples are passed with it.
    inference_chunk: int = 1024
    # torch CPU threads while fitting / encoding; None leaves torch's setting alone. On a
    # loaded machine one thread can be many times faster than two for small batches
    # (OpenMP threads wait on each other). BDs are bitwise reproducible per thread count.
    threads: Optional[int] = None
    # RAED-KLPENALTY's BD: 'sample' draws it from the encoder's N(mean, variance), as
    # the paper does (Sec. 3, 4.4); 'mean' takes the mean (for comparison). The draw is
    # keyed by (seed, controller, encoding round): docs/MODELS.md.
    kl_bd: str = 'sample'

    def __post_init__(self):
        """Validate every field; a bad value raises ValueError naming it."""
        if isinstance(self.adam_betas, list):   # from JSON / YAML
            self.adam_betas = tuple(self.adam_betas)
        validate(self)


def _require(condition, field, message):
    if not condition:
        raise ValueError(f'training.{field}: {message}')


def validate(config):
    """Raise ValueError naming the field when a value of ``config`` is out of range."""
    _require(_is_int(config.batch_size) and config.batch_size >= 1,
             'batch_size', f'must be an integer >= 1, got {config.batch_size!r}')
    _require(_is_number(config.learning_rate) and config.learning_rate > 0,
             'learning_rate', f'must be > 0, got {config.learning_rate!r}')
    betas = tuple(config.adam_betas)
    _require(len(betas) == 2 and all(_is_number(b) and 0 <= b < 1 for b in betas),
             'adam_betas', f'must be two numbers in [0, 1), got {config.adam_betas!r}')
    _require(_is_int(config.max_epochs) and config.max_epochs >= 1,
             'max_epochs', f'must be an integer >= 1, got {config.max_epochs!r}')
    _require(_is_int(config.early_stopping_window) and config.early_stopping_window >= 1,
             'early_stopping_window', f'must be an integer >= 1, got '
             f'{config.early_stopping_window!r}')
    _require(_is_number(config.validation_fraction) and 0 <= config.validation_fraction < 1,
             'validation_fraction', f'must be in [0, 1), got {config.validation_fraction!r}')
    _require(_is_number(config.penalty_weight) and config.penalty_weight >= 0,
             'penalty_weight', f'must be >= 0, got {config.penalty_weight!r}')
    _require(config.max_train_samples is None
             or (_is_int(config.max_train_samples) and config.max_train_samples >= 2),
             'max_train_samples', f'must be None or an integer >= 2, got '
             f'{config.max_train_samples!r}')
    device = str(config.device)
    _require(device in DEVICES or device.startswith('cuda:'),
             'device', f'must be one of {DEVICES} or cuda:N, got {config.device!r}')
    _require(config.fast_dtype in FAST_DTYPES,
             'fast_dtype', f'must be one of {FAST_DTYPES}, got {config.fast_dtype!r}')
    _require(config.micro_batch is None
             or (_is_int(config.micro_batch) and config.micro_batch >= 1),
             'micro_batch', f'must be None or an integer >= 1, got {config.micro_batch!r}')
    _require(_is_int(config.inference_chunk) and config.inference_chunk >= 1,
             'inference_chunk', f'must be an integer >= 1, got {config.inference_chunk!r}')
    _require(config.threads is None or (_is_int(config.threads) and config.threads >= 1),
             'threads', f'must be None or an integer >= 1, got {config.threads!r}')
    _require(config.kl_bd in KL_BDS,
             'kl_bd', f'must be one of {KL_BDS}, got {config.kl_bd!r}')


def _is_int(value):
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@contextlib.contextmanager
def torch_threads(count):
    """Run the block with ``count`` torch CPU threads (None: unchanged), then restore."""
    if count is None:
        yield
        return
    import torch
    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def resolve_device(config):
    """Return the torch device of ``config``: 'auto' asks torch whether CUDA is there."""
    import torch
    if config.device == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    device = torch.device(config.device)
    if device.type == 'cuda' and not torch.cuda.is_available():
        raise ValueError(f'training.device: {config.device!r} requested but CUDA is not '
                         'available')
    return device


@functools.lru_cache(maxsize=None)
def cpu_has_native_bfloat16():
    """
    Tell whether this CPU computes bfloat16 in hardware (AMX or AVX512-BF16).

    Without it oneDNN emulates bfloat16 and autocast makes training slower, not
    faster, so the fast path then stays in float32.
    """
    try:
        text = pathlib.Path('/proc/cpuinfo').read_text()
    except OSError:
        return False
    flags = set(text.split())
    return bool(flags & {'amx_bf16', 'avx512_bf16'})


def autocast_dtype(config, device):
    """Return the autocast dtype of the fast path on ``device``, or None for float32."""
    import torch
    if not config.fast_path or config.fast_dtype == 'float32':
        return None
    if config.fast_dtype == 'bfloat16':
        return torch.bfloat16
    if device.type == 'cuda':
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else None
    return torch.bfloat16 if cpu_has_native_bfloat16() else None
