"""
Camera pixels of a sensor_msgs/Image, in any encoding a camera driver uses, as RGB.

Colour segmentation works on RGB; a monochrome or depth-like stream becomes a
grey RGB image (saturation 0), so its objects are segmented by brightness
alone (HSV ranges with saturation from 0). 16-bit values are scaled by
1/256, 32FC1 values are taken as brightness in [0, 1].
"""

import cv2
import numpy as np

# encoding -> (channels, numpy dtype, OpenCV conversion to RGB or None)
ENCODINGS = {
    'rgb8': (3, np.uint8, None),
    'bgr8': (3, np.uint8, cv2.COLOR_BGR2RGB),
    'rgba8': (4, np.uint8, cv2.COLOR_RGBA2RGB),
    'bgra8': (4, np.uint8, cv2.COLOR_BGRA2RGB),
    'mono8': (1, np.uint8, cv2.COLOR_GRAY2RGB),
    'mono16': (1, np.uint16, cv2.COLOR_GRAY2RGB),
    '16UC1': (1, np.uint16, cv2.COLOR_GRAY2RGB),
    '32FC1': (1, np.float32, cv2.COLOR_GRAY2RGB),
}


class UnsupportedEncoding(ValueError):
    """The image's encoding is none of :data:`ENCODINGS`."""


def to_rgb(height, width, encoding, is_bigendian, step, data):
    """
    Return the pixels as an RGB (height, width, 3) uint8 array.

    Raises :class:`UnsupportedEncoding` for an unknown encoding and ValueError
    when ``step`` or the data length do not fit the size.
    """
    if encoding not in ENCODINGS:
        raise UnsupportedEncoding(f'unsupported image encoding {encoding!r}; expected one '
                                  f'of {", ".join(ENCODINGS)}')
    channels, dtype, conversion = ENCODINGS[encoding]
    itemsize = np.dtype(dtype).itemsize
    row = width * channels * itemsize
    if height < 1 or width < 1 or step < row:
        raise ValueError(f'image {width} x {height} {encoding}: step {step} < row {row} bytes')
    if len(data) < step * height:
        raise ValueError(f'image {width} x {height} {encoding}: {len(data)} bytes, '
                         f'expected {step * height}')
    buffer = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = buffer[:, :row].view(np.dtype(dtype).newbyteorder('>' if is_bigendian else '<'))
    pixels = pixels.reshape(height, width, channels) if channels > 1 \
        else pixels.reshape(height, width)
    if dtype == np.uint16:
        pixels = (pixels >> 8).astype(np.uint8)
    elif dtype == np.float32:
        pixels = np.nan_to_num(pixels.astype(np.float32), nan=0.0)
        pixels = (np.clip(pixels, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    pixels = np.ascontiguousarray(pixels)
    return pixels if conversion is None else cv2.cvtColor(pixels, conversion)
