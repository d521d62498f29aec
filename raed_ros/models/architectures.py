"""
The networks of Tables 2 and 3, as data, and the one builder that reads them.

Each scenario has one table. A convolutional row is ``(filters, kernel, stride)``;
a fully connected row is the number of neurons. The paper gives no padding and no
linear layer between the convolutions and the latent, and none is needed: with
zero padding the shapes close exactly (checked by :func:`conv_sizes` when a network
is built), e.g. Table 2's AE encoder maps 40 -> 32 -> 13 -> 7 -> 1.

Choices the paper leaves open, with the reason:

* hidden activation: leaky ReLU (slope 0.01). The tables have layers of 2 filters
  and a 2-D latent; a unit that a plain ReLU kills would take half of such a layer
  with it, and a leaky slope keeps a gradient through it.
* latent: no activation, so a BD is any point of R^2 (the KL / linear penalties of
  Sec. 3 are what bound it, not a squashing function).
* output: a sigmoid, because observations are pixel activations in [0, 1] and
  Appendix A reads predictions on that scale (thresholded at 0.5).
* reshape: the 2-D latent enters a decoder as a 2-channel 1 x 1 image (the output
  of an AE encoder already has that shape).
* air-hockey AE decoder (not listed in Table 3; Sec. B.2 says it has 6 transposed
  convolutional layers): the mirror of the AE-SMALL encoder, 1 -> 3 -> 5 -> 12 ->
  16 -> 35 -> 40, as Table 2's AE decoder mirrors its encoder. It has exactly 6
  layers and closes on 40 x 40 with the same rules.
* RAED-KLPENALTY: the encoder's output layer has twice the latent size (the mean
  and the log-variance); nothing else changes.
"""

import dataclasses

from raed_ros import paper
import torch
from torch import nn

LEAKY_SLOPE = 0.01   # hidden activation, see the module docstring
# The fast path computes a 1-filter, stride-1 output layer as a matrix product when it
# has at least this many input channels. Measured (raed bench train, 1 thread): 1.2x
# per RAED epoch for Table 2's 40 channels; 2x slower for the AE's 2 channels (81 taps
# of 2 channels each are too little work per added plane).
GEMM_OUTPUT_MIN_CHANNELS = 16
LATENT_DIM = paper.BD_DIMENSIONALITY     # Table 1, "Behavioural Descriptor Dimensionality"
IMAGE_SIZE = paper.OBSERVATION_SHAPE[0]  # Sec. 4.1 / 4.2, "a 40 x 40 image"


@dataclasses.dataclass(frozen=True)
class Architecture:
    """One scenario's networks: rows of Table 2 or Table 3."""

    controller_dim: int
    ae_encoder: tuple      # (filters, kernel, stride) per convolution
    ae_decoder: tuple      # (filters, kernel, stride) per transposed convolution
    raed_encoder: tuple    # neurons per fully connected layer, output layer last
    raed_decoder: tuple    # (filters, kernel, stride) per transposed convolution


ARCHITECTURES = {
    # Table 2 (AE and RAED), Sec. 4.1 controller of 8 parameters.
    'object_arrangement': Architecture(
        controller_dim=paper.CONTROLLER_DIM_OBJECT_ARRANGEMENT,
        ae_encoder=((2, 9, 1), (4, 8, 2), (6, 7, 1), (2, 7, 1)),
        ae_decoder=((6, 7, 1), (4, 7, 1), (2, 8, 2), (1, 9, 1)),
        raed_encoder=(10, 20, 2),
        raed_decoder=((10, 3, 1), (10, 3, 1), (20, 4, 2), (20, 5, 1), (40, 5, 2), (1, 6, 1)),
    ),
    # Table 3 (AE-SMALL, RAED-LARGE), Sec. 4.2 controller of 4 parameters.
    'air_hockey': Architecture(
        controller_dim=paper.CONTROLLER_DIM_AIR_HOCKEY,
        ae_encoder=((10, 6, 1), (10, 5, 2), (20, 5, 1), (20, 4, 2), (30, 3, 1), (2, 3, 1)),
        # Not in Table 3: the mirror of the encoder (see the module docstring).
        ae_decoder=((30, 3, 1), (20, 3, 1), (20, 4, 2), (10, 5, 1), (10, 5, 2), (1, 6, 1)),
        raed_encoder=(20, 30, 40, 40, 30, 20, 2),
        raed_decoder=((10, 2, 1), (10, 3, 1), (20, 3, 1), (20, 3, 1), (30, 3, 1), (40, 3, 1),
                      (60, 5, 1), (60, 5, 2), (1, 6, 1)),
    ),
}


def architecture(scenario):
    """Return the :class:`Architecture` of ``scenario`` (ValueError if unknown)."""
    if scenario not in ARCHITECTURES:
        raise ValueError(f'scenario: unknown {scenario!r}; expected one of '
                         f'{tuple(ARCHITECTURES)}')
    return ARCHITECTURES[scenario]


def conv_sizes(size, rows, transposed):
    """
    Return the spatial size after each row, zero padding, as PyTorch computes it.

    Used to check that a table closes (40 -> 1 for encoders, 1 -> 40 for decoders)
    before any weight is made, so a wrong row is a clear error, not a shape crash.
    """
    sizes = []
    for _, kernel, stride in rows:
        size = (size - 1) * stride + kernel if transposed else (size - kernel) // stride + 1
        sizes.append(size)
    return sizes


def _conv_stack(rows, in_channels, transposed, name):
    start, end = (1, IMAGE_SIZE) if transposed else (IMAGE_SIZE, 1)
    sizes = conv_sizes(start, rows, transposed)
    if sizes[-1] != end:
        raise ValueError(f'{name}: the rows map {start} -> {sizes} instead of ending at {end}')
    conv = nn.ConvTranspose2d if transposed else nn.Conv2d
    layers = []
    for index, (filters, kernel, stride) in enumerate(rows):
        layers.append(conv(in_channels, filters, kernel, stride))
        if index < len(rows) - 1:
            layers.append(nn.LeakyReLU(LEAKY_SLOPE, inplace=True))  # one tensor less per layer
        in_channels = filters
    return layers


class ImageEncoder(nn.Module):
    """AE encoder: a (B, 1, 40, 40) image to a (B, latent) vector."""

    def __init__(self, rows, name='ae_encoder'):
        """Build the convolutions of ``rows``; the last row's filters are the latent size."""
        super().__init__()
        self.layers = nn.Sequential(*_conv_stack(rows, 1, False, name))

    def forward(self, image):
        """Encode; the 1 x 1 output map is flattened to the latent vector."""
        return self.layers(image).flatten(1)


class ControllerEncoder(nn.Module):
    """RAED encoder: a (B, controller_dim) controller to a (B, width of last row) vector."""

    def __init__(self, controller_dim, widths):
        """Build the fully connected layers of ``widths``, the output layer last."""
        super().__init__()
        layers = []
        for index, width in enumerate(widths):
            layers.append(nn.Linear(controller_dim, width))
            if index < len(widths) - 1:
                layers.append(nn.LeakyReLU(LEAKY_SLOPE, inplace=True))
            controller_dim = width
        self.layers = nn.Sequential(*layers)

    def forward(self, controller):
        """
        Encode controllers.

        In eval mode each row is computed on its own (a product and a sum over the
        inputs, in a fixed order), so a controller's BD is bitwise the same whatever
        other controllers share its batch; a matrix product's blocking would change
        the rounding with the batch size.
        """
        if self.training:
            return self.layers(controller)
        for layer in self.layers:
            if isinstance(layer, nn.Linear):
                products = controller[:, :, None] * layer.weight.t()[None]
                controller = products.sum(1) + layer.bias
            else:
                controller = layer(controller)
        return controller


class _ShiftAdd(torch.autograd.Function):
    """Sum k x k shifted planes into one image (col2im without F.fold's slow loops)."""

    @staticmethod
    def forward(ctx, taps, kernel):
        count, batch, height, width = taps.shape
        # float32 sum even under bfloat16 autocast: 36 rounded additions would drift.
        image = taps.new_zeros(batch, height + kernel - 1, width + kernel - 1,
                               dtype=torch.float32)
        for tap in range(count):
            i, j = divmod(tap, kernel)
            image[:, i:i + height, j:j + width] += taps[tap]
        ctx.kernel, ctx.size, ctx.dtype = kernel, (height, width), taps.dtype
        return image

    @staticmethod
    def backward(ctx, grad):
        kernel, (height, width) = ctx.kernel, ctx.size
        taps = [grad[:, i:i + height, j:j + width] for i in range(kernel) for j in range(kernel)]
        return torch.stack(taps).to(ctx.dtype), None


def single_channel_transposed_conv(x, layer):
    """
    Compute ``layer`` (a stride-1 ConvTranspose2d with 1 output filter) as a GEMM.

    oneDNN runs a transposed convolution with a single output filter (the output
    layers of Tables 2 and 3) far below its speed for wider layers. Here every
    kernel tap is one row of a matrix product over the input channels, and the
    taps are then added at their offsets. Same weights, same result up to float
    rounding; part of the fast path.
    """
    batch, channels, height, width = x.shape
    kernel = layer.kernel_size[0]
    rows = x.permute(0, 2, 3, 1).reshape(batch * height * width, channels)
    taps = torch.matmul(layer.weight.reshape(channels, kernel * kernel).t(), rows.t())
    image = _ShiftAdd.apply(taps.view(kernel * kernel, batch, height, width), kernel)
    return (image + layer.bias)[:, None]


class ImageDecoder(nn.Module):
    """A decoder of AE or RAED: a (B, latent) vector to a (B, 1, 40, 40) image in [0, 1]."""

    def __init__(self, rows, latent_dim=LATENT_DIM, name='decoder'):
        """Build the transposed convolutions of ``rows`` from a latent_dim x 1 x 1 input."""
        super().__init__()
        self.layers = nn.Sequential(*_conv_stack(rows, latent_dim, True, name))
        # Fast path switch (set by the Representation); it changes no weight.
        self.gemm_output_layer = False

    def forward(self, z):
        """Decode: reshape z to a 1 x 1 image, deconvolve, squash into [0, 1]."""
        image = z[:, :, None, None]
        last = self.layers[-1]
        if (self.gemm_output_layer and last.out_channels == 1 and last.stride == (1, 1)
                and last.in_channels >= GEMM_OUTPUT_MIN_CHANNELS):
            image = single_channel_transposed_conv(self.layers[:-1](image), last)
        else:
            image = self.layers(image)
        return torch.sigmoid(image)


def from_dict(values):
    """Rebuild an :class:`Architecture` from ``dataclasses.asdict`` output (lists allowed)."""
    def rows(value):
        return tuple(tuple(v) if isinstance(v, (list, tuple)) else v for v in value)
    try:
        return Architecture(controller_dim=int(values['controller_dim']),
                            **{key: rows(values[key]) for key in
                               ('ae_encoder', 'ae_decoder', 'raed_encoder', 'raed_decoder')})
    except (KeyError, TypeError) as error:
        raise ValueError(f'architecture: not a valid table: {error}') from error


def image_networks(arch):
    """Return the AE's ``(encoder, decoder)``: image -> latent -> image (Table 2 / 3)."""
    if arch.ae_encoder[-1][0] != LATENT_DIM:
        raise ValueError(f'ae_encoder: last row must have {LATENT_DIM} filters')
    return (ImageEncoder(arch.ae_encoder), ImageDecoder(arch.ae_decoder, name='ae_decoder'))


def controller_networks(arch, outputs=LATENT_DIM):
    """
    Return a RAED's ``(encoder, decoder)``: controller -> ``outputs`` values -> image.

    The latent the decoder reads has ``LATENT_DIM`` values; an encoder may output
    more (RAED-KLPENALTY: a mean and a log-variance, twice as many).
    """
    widths = list(arch.raed_encoder)
    if widths[-1] != LATENT_DIM:
        raise ValueError(f'raed_encoder: output layer must have {LATENT_DIM} neurons')
    widths[-1] = outputs
    return (ControllerEncoder(arch.controller_dim, widths),
            ImageDecoder(arch.raed_decoder, name='raed_decoder'))


def build_networks(method, scenario_or_architecture):
    """
    Return ``(encoder, decoder)`` for ``method`` from a scenario's table.

    ``scenario_or_architecture`` is a scenario name (Table 2 / Table 3) or an
    :class:`Architecture`. ``ae`` encodes images; ``raed``, ``raed-kl`` and
    ``raed-lin`` encode controllers (``raed-kl``'s encoder outputs mean and
    log-variance, twice the latent size). All decoders share :class:`ImageDecoder`.
    The learners call :func:`image_networks` / :func:`controller_networks` directly.
    """
    arch = scenario_or_architecture
    if not isinstance(arch, Architecture):
        arch = architecture(arch)
    if method == 'ae':
        return image_networks(arch)
    if method in ('raed', 'raed-lin'):
        return controller_networks(arch)
    if method == 'raed-kl':
        return controller_networks(arch, outputs=2 * LATENT_DIM)
    raise ValueError(f'method: unknown {method!r}; expected one of {paper.METHODS}')
