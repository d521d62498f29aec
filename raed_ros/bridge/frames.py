"""
Camera pixels as labs' drivers publish them, as RGB, and back for stand-in cameras.

:func:`to_rgb` reads a sensor_msgs/Image in any encoding of :data:`ENCODINGS`
(the names of sensor_msgs/image_encodings.hpp): RGB / BGR with or without
alpha, 8 or 16 bits; monochrome and depth-like (``mono8``, ``mono16``,
``16UC1``, ``32FC1``); YUV 4:2:2 (``yuv422`` and ``uyvy``: UYVY byte order,
``yuyv`` and ``yuv422_yuy2``: YUYV; an even width); raw Bayer mosaics of the
four patterns, 8 or 16 bits (``bayer_rggb8`` ... ``bayer_grbg16``, demosaiced
by OpenCV's edge-aware interpolation; cv_bridge's pattern table). YUV is
converted as cv_bridge converts it (OpenCV's BT.601, video range).
:func:`compressed_to_rgb` reads a sensor_msgs/CompressedImage as
image_transport's ``compressed`` plugin writes it (JPEG, PNG or TIFF; the
``format`` string says what the pixels were: :func:`compressed_format`);
``compressedDepth`` is refused; :func:`compressed_size` reads a JPEG's or
PNG's size from its header alone. :func:`from_rgb` and :func:`to_compressed`
are the way back, for a camera that publishes such frames.

Colour segmentation works on RGB; a monochrome or depth-like stream becomes a
grey RGB image (saturation 0), so its objects are segmented by brightness
alone (HSV ranges with saturation from 0). 16-bit values are scaled by
1/256, 32FC1 values are taken as brightness in [0, 1].
"""

import struct

import cv2
import numpy as np

# encoding -> (channels, numpy dtype, OpenCV conversion to RGB or None). A YUV
# 4:2:2 pixel is 2 bytes (OpenCV's 2-channel form), a Bayer pixel one sample.
# OpenCV names a Bayer pattern by the 2 x 2 block that starts at the second row
# and column, so ROS's bayer_rggb is OpenCV's BayerBG (as in cv_bridge).
ENCODINGS = {
    'rgb8': (3, np.uint8, None),
    'bgr8': (3, np.uint8, cv2.COLOR_BGR2RGB),
    'rgba8': (4, np.uint8, cv2.COLOR_RGBA2RGB),
    'bgra8': (4, np.uint8, cv2.COLOR_BGRA2RGB),
    'rgb16': (3, np.uint16, None),
    'bgr16': (3, np.uint16, cv2.COLOR_BGR2RGB),
    'rgba16': (4, np.uint16, cv2.COLOR_RGBA2RGB),
    'bgra16': (4, np.uint16, cv2.COLOR_BGRA2RGB),
    'mono8': (1, np.uint8, cv2.COLOR_GRAY2RGB),
    'mono16': (1, np.uint16, cv2.COLOR_GRAY2RGB),
    '16UC1': (1, np.uint16, cv2.COLOR_GRAY2RGB),
    '32FC1': (1, np.float32, cv2.COLOR_GRAY2RGB),
    'yuv422': (2, np.uint8, cv2.COLOR_YUV2RGB_UYVY),
    'uyvy': (2, np.uint8, cv2.COLOR_YUV2RGB_UYVY),
    'yuyv': (2, np.uint8, cv2.COLOR_YUV2RGB_YUYV),
    'yuv422_yuy2': (2, np.uint8, cv2.COLOR_YUV2RGB_YUYV),
    'bayer_rggb8': (1, np.uint8, cv2.COLOR_BayerBG2RGB_EA),
    'bayer_bggr8': (1, np.uint8, cv2.COLOR_BayerRG2RGB_EA),
    'bayer_gbrg8': (1, np.uint8, cv2.COLOR_BayerGR2RGB_EA),
    'bayer_grbg8': (1, np.uint8, cv2.COLOR_BayerGB2RGB_EA),
    'bayer_rggb16': (1, np.uint16, cv2.COLOR_BayerBG2RGB_EA),
    'bayer_bggr16': (1, np.uint16, cv2.COLOR_BayerRG2RGB_EA),
    'bayer_gbrg16': (1, np.uint16, cv2.COLOR_BayerGR2RGB_EA),
    'bayer_grbg16': (1, np.uint16, cv2.COLOR_BayerGB2RGB_EA),
}
YUV422 = frozenset(('yuv422', 'uyvy', 'yuyv', 'yuv422_yuy2'))
# Bayer encoding -> its pattern, the colours of the 2 x 2 block at (0, 0) row by row.
BAYER = {name: name[6:10] for name in ENCODINGS if name.startswith('bayer_')}
MONOCHROME = frozenset(('mono8', 'mono16', '16UC1', '32FC1'))

# CompressedImage: the compressions read (the word before "compressed" in the
# format, or the whole format of an older publisher) and the largest image
# decoded (a header can claim any size; 2**26 pixels = 8192 x 8192).
COMPRESSIONS = ('jpeg', 'jpg', 'png', 'tiff', 'tif')
MAX_COMPRESSED_PIXELS = 1 << 26
FORMAT_FORMS = ("'<encoding>; <jpeg|png|tiff> compressed [<encoding>]' (image_transport), "
                "or 'jpeg', 'png', 'tiff' alone")


class UnsupportedEncoding(ValueError):
    """The image's encoding (or compressed format) is none that this module reads."""


def _unsupported(encoding):
    return UnsupportedEncoding(f'unsupported image encoding {encoding!r}; expected one '
                               f'of {", ".join(ENCODINGS)}')


def to_rgb(height, width, encoding, is_bigendian, step, data):
    """
    Return the pixels as an RGB (height, width, 3) uint8 array.

    Raises :class:`UnsupportedEncoding` for an unknown encoding and ValueError
    when the size, ``step`` or the data length do not fit (a YUV 4:2:2 image
    needs an even width).
    """
    if encoding not in ENCODINGS:
        raise _unsupported(encoding)
    channels, dtype, _ = ENCODINGS[encoding]
    itemsize = np.dtype(dtype).itemsize
    row = width * channels * itemsize
    if height < 1 or width < 1:
        raise ValueError(f'image {width} x {height} {encoding}: no pixels')
    if encoding in YUV422 and width % 2:
        raise ValueError(f'image {width} x {height} {encoding}: YUV 4:2:2 needs an even '
                         f'width (two pixels share their U and V), got {width}')
    if step < row:
        raise ValueError(f'image {width} x {height} {encoding}: step {step} < row {row} bytes')
    if len(data) < step * height:
        raise ValueError(f'image {width} x {height} {encoding}: {len(data)} bytes, '
                         f'expected {step * height}')
    buffer = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = buffer[:, :row].view(np.dtype(dtype).newbyteorder('>' if is_bigendian else '<'))
    pixels = pixels.reshape(height, width, channels) if channels > 1 \
        else pixels.reshape(height, width)
    return _pixels_to_rgb(pixels, encoding)


def _pixels_to_rgb(pixels, layout):
    """Return (H, W[, C]) pixels of ``layout``'s channels (any supported dtype) as RGB."""
    _, _, conversion = ENCODINGS[layout]
    if pixels.dtype.kind == 'u' and pixels.dtype.itemsize == 2:
        pixels = (pixels >> 8).astype(np.uint8)
    elif pixels.dtype.kind == 'f':
        pixels = np.nan_to_num(pixels.astype(np.float32), nan=0.0)
        pixels = (np.clip(pixels, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    elif pixels.dtype != np.uint8:
        raise ValueError(f'{layout} pixels of type {pixels.dtype}: expected 8 or 16-bit '
                         'unsigned or 32-bit float')
    pixels = np.ascontiguousarray(pixels)
    return pixels if conversion is None else cv2.cvtColor(pixels, conversion)


# --- the way back: a stand-in camera's frames ------------------------------------------

_FROM_RGB = {'bgr': cv2.COLOR_RGB2BGR, 'rgba': cv2.COLOR_RGB2RGBA,
             'bgra': cv2.COLOR_RGB2BGRA}


def from_rgb(rgb, encoding):
    """
    Return ``(data, step)``: an RGB (H, W, 3) uint8 image as Image pixels of ``encoding``.

    Little-endian (``is_bigendian`` 0), rows unpadded. What :func:`to_rgb`
    reads back is the image itself for the RGB / BGR encodings (16 bits: each
    value x 257), its grey (OpenCV's RGB -> grey) for the monochrome ones, and
    OpenCV's YUV 4:2:2 (even width) or a Bayer mosaic sampled from it, which
    lose colour detail at edges. Raises :class:`UnsupportedEncoding` or
    ValueError.
    """
    rgb = np.ascontiguousarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f'from_rgb: expected an (H, W, 3) uint8 image, got {rgb.shape} '
                         f'{rgb.dtype}')
    if encoding not in ENCODINGS:
        raise _unsupported(encoding)
    height, width, _ = rgb.shape
    channels, dtype, _ = ENCODINGS[encoding]
    if encoding in YUV422:
        if width % 2:
            raise ValueError(f'from_rgb {encoding}: YUV 4:2:2 needs an even width, got '
                             f'{width}')
        pixels = cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_UYVY if encoding in ('yuv422', 'uyvy')
                              else cv2.COLOR_RGB2YUV_YUYV)
    elif encoding in BAYER:
        pixels = np.empty((height, width), dtype=np.uint8)
        for index, colour in enumerate(BAYER[encoding]):
            row, column = divmod(index, 2)
            pixels[row::2, column::2] = rgb[row::2, column::2, 'rgb'.index(colour)]
    elif channels == 1:
        pixels = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    else:
        code = _FROM_RGB.get(encoding.rstrip('0123456789'))
        pixels = rgb if code is None else cv2.cvtColor(rgb, code)
    if dtype == np.uint16:
        pixels = pixels.astype('<u2') * 257
    elif dtype == np.float32:
        pixels = (pixels / np.float32(255.0)).astype('<f4')
    pixels = np.ascontiguousarray(pixels)
    return pixels.tobytes(), width * channels * np.dtype(dtype).itemsize


# --- sensor_msgs/CompressedImage --------------------------------------------------------

def compressed_format(text):
    """
    Return ``(compression, layout)`` of a CompressedImage ``format`` string.

    ``layout`` is the encoding of the decoded pixels' channels (OpenCV's
    order): image_transport's ``compressed`` plugin writes
    ``'<encoding>; <jpeg|png|tiff> compressed <target>'``, e.g. ``'rgb8; jpeg
    compressed bgr8'``, ``'mono8; jpeg compressed mono8'``, ``'bgr8; png
    compressed bgr8'``; the target is left out where the pixels stay as they
    were (``'mono16; png compressed '``, ``'bayer_rggb8; png compressed '``,
    TIFF), and an older publisher writes ``'jpeg'`` or ``'png'`` alone (layout
    None: by the channels decoded, grey or BGR(A)). Raises
    :class:`UnsupportedEncoding` for ``compressedDepth`` (depth images) or
    anything else.
    """
    text = str(text).strip()
    if 'compresseddepth' in text.lower():
        raise UnsupportedEncoding(
            f'unsupported compressed format {text!r}: compressedDepth (image_transport '
            "depth plugin) holds depth, not a camera's colours; subscribe to the colour "
            'image (raw or compressed)')
    encoding, split, rest = text.partition(';')
    if not split:
        if text.lower() in COMPRESSIONS:
            return text.lower(), None
        raise UnsupportedEncoding(f'unsupported compressed format {text!r}; expected '
                                  f'{FORMAT_FORMS}')
    words = rest.split()
    encoding = encoding.strip()
    if len(words) not in (2, 3) or words[1] != 'compressed' \
            or words[0].lower() not in COMPRESSIONS:
        raise UnsupportedEncoding(f'unsupported compressed format {text!r}; expected '
                                  f'{FORMAT_FORMS}')
    layout = words[2] if len(words) == 3 else encoding
    if layout not in ENCODINGS:
        raise UnsupportedEncoding(f'unsupported compressed format {text!r}: pixels of '
                                  f'encoding {layout!r}; expected one of '
                                  f'{", ".join(ENCODINGS)}')
    return words[0].lower(), layout


_BARE_LAYOUTS = {1: 'mono8', 3: 'bgr8', 4: 'bgra8'}


def compressed_to_rgb(format, data):   # noqa: A002 (the message field's name)
    """
    Return a CompressedImage's pixels as an RGB (height, width, 3) uint8 array.

    ``format`` is the message's ``format`` (:func:`compressed_format`),
    ``data`` its bytes. Raises :class:`UnsupportedEncoding` for a format not
    read here and ValueError for data that do not decode (corrupt, truncated,
    over :data:`MAX_COMPRESSED_PIXELS`) or whose channels do not fit the format.
    """
    compression, layout = compressed_format(format)
    data = bytes(data)
    if not data:
        raise ValueError(f'compressed image ({format!r}): no data')
    _check_header(data, format)
    try:
        pixels = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as error:
        raise ValueError(f'compressed image ({format!r}): {len(data)} bytes that do not '
                         f'decode ({" ".join(str(error).split())[-120:]})') from None
    if pixels is None or pixels.size == 0:
        raise ValueError(f'compressed image ({format!r}): {len(data)} bytes that do not '
                         f'decode as {compression} (corrupt or another format)')
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    if channels == 1 and pixels.ndim == 3:
        pixels = pixels[:, :, 0]
    if layout is None:
        layout = _BARE_LAYOUTS.get(channels)
        if layout is None:
            raise ValueError(f'compressed image ({format!r}): {channels} channels decoded')
    if ENCODINGS[layout][0] != channels:
        raise ValueError(f'compressed image ({format!r}): {channels} channel(s) decoded, '
                         f'{layout} has {ENCODINGS[layout][0]}')
    if layout in YUV422 and pixels.shape[1] % 2:
        raise ValueError(f'compressed image ({format!r}): YUV 4:2:2 of odd width '
                         f'{pixels.shape[1]}')
    return _pixels_to_rgb(pixels, layout)


_JPEG_FRAME_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def compressed_size(data):
    """
    Return ``(width, height)`` of JPEG or PNG ``data`` from its header, without decoding.

    None for another format (TIFF); ValueError for a JPEG or PNG header that
    does not read.
    """
    data = bytes(data)
    if data[:8] == _PNG_SIGNATURE:
        if len(data) < 24 or data[12:16] != b'IHDR':
            raise ValueError('PNG data without their IHDR header')
        return struct.unpack('>II', data[16:24])
    if data[:2] != b'\xff\xd8':
        return None
    width, height, _ = _jpeg_header(data)
    return width, height


def _jpeg_header(data):
    """Return (width, height, start of the first scan or None) of JPEG ``data``."""
    position, size = 2, None
    while position + 4 <= len(data):
        if data[position] != 0xFF:
            raise ValueError(f'JPEG data: no marker at byte {position}')
        marker = data[position + 1]
        if marker == 0xFF:                            # fill byte
            position += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD7:  # markers without a segment
            position += 2
            continue
        if marker == 0xDA and size is not None:       # the scan: the image data follow
            return (*size, position)
        length, = struct.unpack_from('>H', data, position + 2)
        if marker in _JPEG_FRAME_MARKERS and position + 9 <= len(data):
            height, width = struct.unpack_from('>HH', data, position + 5)
            size = (width, height)
        if marker in (0xD9, 0xDA) or length < 2:
            break
        position += 2 + length
    if size is None:
        raise ValueError('JPEG data without a frame header')
    return (*size, None)


def _check_header(data, text):
    """Refuse data whose header claims too many pixels, or a JPEG cut short."""
    try:
        size = compressed_size(data)
        scan = _jpeg_header(data)[2] if data[:2] == b'\xff\xd8' else 0
    except ValueError:
        return    # a header this reader does not follow: the decoder judges
    if size is not None and size[0] * size[1] > MAX_COMPRESSED_PIXELS:
        raise ValueError(f'compressed image ({text!r}): {size[0]} x {size[1]} pixels, '
                         f'more than {MAX_COMPRESSED_PIXELS}')
    # libjpeg decodes a JPEG cut short with a warning (grey where data are missing);
    # its end marker cannot occur in the scan data (0xFF is stuffed there).
    if scan is None or (scan and data.find(b'\xff\xd9', scan) < 0):
        raise ValueError(f'compressed image ({text!r}): JPEG data without their '
                         f'{"scan" if scan is None else "end marker"} ({len(data)} bytes; '
                         'truncated?)')


def to_compressed(rgb, encoding, compression, quality=95, png_level=3):
    """
    Return ``(format, data)``: an RGB image as image_transport's ``compressed`` plugin sends it.

    The image is first what a camera of ``encoding`` publishes
    (:func:`from_rgb`), then compressed as the plugin does: ``compression``
    ``jpeg`` (colour -> ``'<encoding>; jpeg compressed bgr8'``, anything else
    as grey: ``'<encoding>; jpeg compressed mono8'``) or ``png`` (colour ->
    ``'<encoding>; png compressed bgr8'`` or ``bgr16``, monochrome and Bayer
    unchanged: ``'<encoding>; png compressed '``). YUV 4:2:2 goes as grey in
    JPEG and not at all in PNG, as with the plugin (ValueError).
    """
    if compression not in ('jpeg', 'png'):
        raise ValueError(f'compression: jpeg | png, got {compression!r}')
    if encoding not in ENCODINGS:
        raise _unsupported(encoding)
    data, step = from_rgb(rgb, encoding)
    height, width, _ = np.shape(rgb)
    channels, dtype, _ = ENCODINGS[encoding]
    colour = channels in (3, 4)
    sixteen = dtype == np.uint16
    pixels = to_rgb(height, width, encoding, 0, step, data)   # what cv_bridge hands on
    if compression == 'jpeg':
        target = 'bgr8' if colour else 'mono8'
        image = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR if colour else cv2.COLOR_RGB2GRAY)
        params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    else:
        if encoding in YUV422:
            raise ValueError(f'png compression of {encoding}: the compressed plugin takes 8 '
                             'or 16-bit images of 1 or 3 channels')
        raw = np.frombuffer(data, dtype=np.dtype(dtype).newbyteorder('<'))
        if colour:
            target = 'bgr16' if sixteen else 'bgr8'
            shape = (height, width, channels)
            image = raw.reshape(shape).astype(dtype)
            to_bgr = {'rgb': cv2.COLOR_RGB2BGR, 'rgba': cv2.COLOR_RGBA2BGR,
                      'bgra': cv2.COLOR_BGRA2BGR}.get(encoding.rstrip('0123456789'))
            image = image if to_bgr is None else cv2.cvtColor(image, to_bgr)
        elif dtype == np.float32:
            raise ValueError('png compression of 32FC1: the compressed plugin takes 8 or '
                             '16-bit images')
        else:
            target = ''
            image = raw.reshape(height, width).astype(dtype)
        params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)]
    ok, encoded = cv2.imencode('.jpg' if compression == 'jpeg' else '.png',
                               np.ascontiguousarray(image), params)
    if not ok:
        raise ValueError(f'{compression} compression of {encoding} failed')
    return f'{encoding}; {compression} compressed {target}', encoded.tobytes()
