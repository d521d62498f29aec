"""
Cameras as labs have them: every encoding and image_transport's compressed frames, to RGB.

Without ROS: a synthetic scene (a table on a floor, red, green and blue
patches) goes out through :func:`frames.from_rgb` / :func:`frames.to_compressed`
and back through :func:`frames.to_rgb` / :func:`frames.compressed_to_rgb`. The
RGB encodings come back exactly, the monochrome ones as the scene's grey; YUV
4:2:2, Bayer and JPEG lose detail at colour edges, so there each patch's
colour (the Bayer patterns' naming in OpenCV is shifted against ROS's: a wrong
table would swap red and blue) and the table's and patches' geometry are
checked. Then the stand-in camera's frame through the bridge's table view,
and bad frames and formats.
"""

import struct
import zlib

import cv2
import numpy as np
import pytest
from raed_ros.bridge import frames, stand_in

H, W = 48, 64
FLOOR, TABLE = (40, 40, 40), (200, 200, 200)
# name -> (RGB, rows, columns): patches on the table, odd and even edges.
PATCHES = {'red': ((220, 20, 30), slice(9, 23), slice(9, 25)),
           'green': ((20, 200, 30), slice(24, 38), slice(12, 27)),
           'blue': ((30, 40, 220), slice(14, 33), slice(33, 50))}
TABLE_ROWS, TABLE_COLUMNS = slice(5, 43), slice(6, 57)
EXACT = ('rgb8', 'bgr8', 'rgba8', 'bgra8', 'rgb16', 'bgr16', 'rgba16', 'bgra16')
LOSSY = sorted(frames.YUV422 | set(frames.BAYER))


def scene():
    """Return the synthetic (H, W, 3) uint8 RGB scene."""
    rgb = np.empty((H, W, 3), dtype=np.uint8)
    rgb[:] = FLOOR
    rgb[TABLE_ROWS, TABLE_COLUMNS] = TABLE
    for colour, rows, columns in PATCHES.values():
        rgb[rows, columns] = colour
    return rgb


def interior(region, margin=2):
    """Return a region (rows, columns) shrunk by ``margin`` pixels on each side."""
    rows, columns = region
    return (slice(rows.start + margin, rows.stop - margin),
            slice(columns.start + margin, columns.stop - margin))


def bounding_box(mask):
    """Return (top, bottom, left, right) of a boolean mask's pixels (bottom, right exclusive)."""
    rows, columns = np.nonzero(mask)
    return rows.min(), rows.max() + 1, columns.min(), columns.max() + 1


def assert_looks_like_the_scene(decoded, tolerance=12, geometry_px=1):
    """Assert every patch's colour, and the patches' and the table's place, in ``decoded``."""
    assert decoded.shape == (H, W, 3) and decoded.dtype == np.uint8
    for name, (colour, rows, columns) in PATCHES.items():
        inner = decoded[interior((rows, columns))].reshape(-1, 3).astype(int)
        assert np.abs(inner - colour).max() <= tolerance, name
        mean = inner.mean(axis=0)
        assert int(np.argmax(mean)) == int(np.argmax(colour)), (name, mean)
        # Where the patch is: pixels whose dominant channel is the patch's, strongly.
        channel = int(np.argmax(colour))
        others = [c for c in range(3) if c != channel]
        mask = (decoded[:, :, channel].astype(int)
                - decoded[:, :, others].max(axis=2) > 100)
        expected = (rows.start, rows.stop, columns.start, columns.stop)
        assert np.abs(np.subtract(bounding_box(mask), expected)).max() <= geometry_px, name
    table = (decoded.min(axis=2) > 150) & (np.ptp(decoded, axis=2) < 40)
    expected = (TABLE_ROWS.start, TABLE_ROWS.stop, TABLE_COLUMNS.start, TABLE_COLUMNS.stop)
    assert np.abs(np.subtract(bounding_box(table), expected)).max() <= geometry_px
    floor = decoded[:3, :3].reshape(-1, 3).astype(int)
    assert np.abs(floor - FLOOR).max() <= tolerance


def grey_scene():
    """Return the scene as the monochrome encodings carry it: OpenCV's grey, as RGB."""
    return cv2.cvtColor(cv2.cvtColor(scene(), cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)


# --- Image: every encoding ----------------------------------------------------------------

def test_the_table_names_the_encodings_of_image_encodings_hpp():
    expected = {'rgb8', 'bgr8', 'rgba8', 'bgra8', 'rgb16', 'bgr16', 'rgba16', 'bgra16',
                'mono8', 'mono16', '16UC1', '32FC1', 'yuv422', 'uyvy', 'yuyv', 'yuv422_yuy2'}
    expected |= {f'bayer_{p}{bits}' for p in ('rggb', 'bggr', 'gbrg', 'grbg')
                 for bits in (8, 16)}
    assert set(frames.ENCODINGS) == expected
    assert frames.BAYER['bayer_grbg16'] == 'grbg'
    assert frames.MONOCHROME < set(frames.ENCODINGS)


@pytest.mark.parametrize('encoding', EXACT)
def test_rgb_encodings_round_trip_exactly(encoding):
    data, step = frames.from_rgb(scene(), encoding)
    channels, dtype, _ = frames.ENCODINGS[encoding]
    assert step == W * channels * np.dtype(dtype).itemsize and len(data) == step * H
    assert np.array_equal(frames.to_rgb(H, W, encoding, 0, step, data), scene())


@pytest.mark.parametrize('encoding', sorted(frames.MONOCHROME))
def test_monochrome_encodings_round_trip_the_grey(encoding):
    data, step = frames.from_rgb(scene(), encoding)
    assert np.array_equal(frames.to_rgb(H, W, encoding, 0, step, data), grey_scene())


@pytest.mark.parametrize('encoding', LOSSY)
def test_yuv_and_bayer_keep_each_patch_colour_and_the_geometry(encoding):
    data, step = frames.from_rgb(scene(), encoding)
    assert step == W * (2 if encoding in frames.YUV422 else
                        np.dtype(frames.ENCODINGS[encoding][1]).itemsize)
    decoded = frames.to_rgb(H, W, encoding, 0, step, data)
    assert_looks_like_the_scene(decoded, tolerance=3)


def test_bayer_patterns_sample_the_colours_ros_names():
    """Each pattern's top-left 2 x 2 block holds the colours its ROS name lists."""
    rgb = np.empty((4, 4, 3), dtype=np.uint8)
    rgb[:] = (10, 20, 30)                # R, G, B values told apart by size
    for encoding, pattern in frames.BAYER.items():
        if encoding.endswith('16'):
            continue
        data, step = frames.from_rgb(rgb, encoding)
        mosaic = np.frombuffer(data, np.uint8).reshape(4, 4)
        block = [mosaic[0, 0], mosaic[0, 1], mosaic[1, 0], mosaic[1, 1]]
        assert block == [{'r': 10, 'g': 20, 'b': 30}[c] for c in pattern], encoding
        # A uniform colour demosaics to itself, red as red (no R / B swap).
        assert np.array_equal(frames.to_rgb(4, 4, encoding, 0, step, data),
                              np.broadcast_to(rgb, rgb.shape)), encoding


def test_uyvy_and_yuyv_byte_orders():
    rgb = np.zeros((2, 4, 3), dtype=np.uint8)
    rgb[:] = (200, 50, 50)
    uyvy, _ = frames.from_rgb(rgb, 'yuv422')
    yuyv, _ = frames.from_rgb(rgb, 'yuyv')
    assert frames.from_rgb(rgb, 'uyvy')[0] == uyvy
    assert frames.from_rgb(rgb, 'yuv422_yuy2')[0] == yuyv
    u, y, v, y2 = uyvy[:4]
    assert (y, u, y2, v) == tuple(yuyv[:4]) and y == y2 and v > 128 > u   # reddish: V high
    # Each order read as the other is wrong: the names are not interchangeable.
    wrong = frames.to_rgb(2, 4, 'yuyv', 0, 8, uyvy)
    assert np.abs(wrong.astype(int) - rgb).max() > 50


@pytest.mark.parametrize('encoding', ['rgb16', 'mono16', '16UC1', '32FC1', 'bayer_gbrg16'])
def test_big_endian_frames(encoding):
    data, step = frames.from_rgb(scene(), encoding)
    itemsize = np.dtype(frames.ENCODINGS[encoding][1]).itemsize
    swapped = np.frombuffer(data, np.dtype(f'<u{itemsize}' if itemsize == 2 else '<f4'))
    swapped = swapped.astype(swapped.dtype.newbyteorder('>')).tobytes()
    assert np.array_equal(frames.to_rgb(H, W, encoding, 1, step, swapped),
                          frames.to_rgb(H, W, encoding, 0, step, data))


@pytest.mark.parametrize('encoding', ['yuv422', 'yuyv', 'bayer_rggb8', 'bayer_bggr16', 'bgra16'])
def test_padded_rows(encoding):
    data, step = frames.from_rgb(scene(), encoding)
    padded = np.zeros((H, step + 6), dtype=np.uint8)
    padded[:, :step] = np.frombuffer(data, np.uint8).reshape(H, step)
    padded[:, step:] = 255
    assert np.array_equal(frames.to_rgb(H, W, encoding, 0, step + 6, padded.tobytes()),
                          frames.to_rgb(H, W, encoding, 0, step, data))


def test_bad_frames_are_refused_with_what_is_wrong():
    with pytest.raises(frames.UnsupportedEncoding) as refused:
        frames.to_rgb(2, 2, 'nv21', 0, 2, bytes(6))
    for name in ('nv21', 'rgb8', 'yuv422', 'yuyv', 'bayer_rggb8', 'bayer_grbg16', '32FC1'):
        assert name in str(refused.value)
    with pytest.raises(ValueError, match='even width'):
        frames.to_rgb(4, 5, 'yuv422', 0, 10, bytes(40))
    with pytest.raises(ValueError, match='even width'):
        frames.to_rgb(4, 5, 'yuyv', 0, 12, bytes(48))
    with pytest.raises(ValueError, match=r'step 6 < row 8 bytes'):
        frames.to_rgb(4, 4, 'uyvy', 0, 6, bytes(100))
    with pytest.raises(ValueError, match=r'step 7 < row 8 bytes'):
        frames.to_rgb(4, 4, 'bayer_rggb16', 0, 7, bytes(100))
    with pytest.raises(ValueError, match=r'31 bytes, expected 32'):
        frames.to_rgb(4, 4, 'yuv422', 0, 8, bytes(31))
    with pytest.raises(ValueError, match=r'15 bytes, expected 16'):
        frames.to_rgb(4, 4, 'bayer_rggb8', 0, 4, bytes(15))
    with pytest.raises(ValueError, match='no pixels'):
        frames.to_rgb(0, 4, 'rgb8', 0, 12, b'')
    with pytest.raises(frames.UnsupportedEncoding, match='nv21'):
        frames.from_rgb(scene(), 'nv21')
    with pytest.raises(ValueError, match='even width'):
        frames.from_rgb(scene()[:, :5], 'yuv422')
    with pytest.raises(ValueError, match=r'\(H, W, 3\) uint8'):
        frames.from_rgb(scene()[:, :, 0], 'rgb8')


# --- CompressedImage ------------------------------------------------------------------------

@pytest.mark.parametrize('encoding, compression, expected_format', [
    ('rgb8', 'jpeg', 'rgb8; jpeg compressed bgr8'),
    ('bgr8', 'jpeg', 'bgr8; jpeg compressed bgr8'),
    ('rgba8', 'jpeg', 'rgba8; jpeg compressed bgr8'),
    ('rgb8', 'png', 'rgb8; png compressed bgr8'),
    ('bgr8', 'png', 'bgr8; png compressed bgr8'),
    ('bgra8', 'png', 'bgra8; png compressed bgr8'),
    ('rgb16', 'png', 'rgb16; png compressed bgr16'),
    ('rgb16', 'jpeg', 'rgb16; jpeg compressed bgr8'),
    ('bayer_rggb8', 'png', 'bayer_rggb8; png compressed '),
    ('bayer_grbg16', 'png', 'bayer_grbg16; png compressed ')])
def test_compressed_colour_round_trips(encoding, compression, expected_format):
    text, data = frames.to_compressed(scene(), encoding, compression)
    assert text == expected_format
    assert frames.compressed_size(data) == (W, H)
    decoded = frames.compressed_to_rgb(text, data)
    if compression == 'png' and encoding not in frames.BAYER:
        assert np.array_equal(decoded, scene())                  # PNG is lossless
    else:
        assert_looks_like_the_scene(decoded, tolerance=24 if compression == 'jpeg' else 3)


@pytest.mark.parametrize('encoding, compression, expected_format', [
    ('mono8', 'jpeg', 'mono8; jpeg compressed mono8'),
    ('mono16', 'jpeg', 'mono16; jpeg compressed mono8'),
    ('mono8', 'png', 'mono8; png compressed '),
    ('mono16', 'png', 'mono16; png compressed '),
    ('16UC1', 'png', '16UC1; png compressed '),
    ('yuv422', 'jpeg', 'yuv422; jpeg compressed mono8'),       # the plugin sends it grey
    ('bayer_rggb8', 'jpeg', 'bayer_rggb8; jpeg compressed mono8')])
def test_compressed_grey_round_trips(encoding, compression, expected_format):
    text, data = frames.to_compressed(scene(), encoding, compression)
    assert text == expected_format
    decoded = frames.compressed_to_rgb(text, data)
    assert decoded.shape == (H, W, 3) and (np.ptp(decoded, axis=2) == 0).all()   # grey
    error = np.abs(decoded.astype(int) - grey_scene())
    if compression == 'png' and encoding in frames.MONOCHROME:
        assert error.max() == 0
    else:
        assert np.median(error) <= 2 and error.max() < 80


def test_the_plugin_formats_seen_in_practice():
    rgb = scene()
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    jpeg = cv2.imencode('.jpg', bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
    png = cv2.imencode('.png', bgr)[1].tobytes()
    grey_jpeg = cv2.imencode('.jpg', grey)[1].tobytes()
    assert np.array_equal(frames.compressed_to_rgb('png', png), rgb)     # an older publisher
    assert np.array_equal(frames.compressed_to_rgb('bgr8; png compressed bgr8', png), rgb)
    assert np.array_equal(frames.compressed_to_rgb(' rgb8; png compressed bgr8 ', png), rgb)
    for text in ('jpeg', 'jpg', 'rgb8; jpeg compressed bgr8', 'bgr8; jpeg compressed bgr8'):
        assert_looks_like_the_scene(frames.compressed_to_rgb(text, jpeg), tolerance=24)
    for text in ('jpeg', 'mono8; jpeg compressed mono8', 'mono8; jpeg compressed '):
        decoded = frames.compressed_to_rgb(text, grey_jpeg)
        assert np.abs(decoded.astype(int) - grey_scene()).max() < 40
    assert frames.compressed_format('rgb8; jpeg compressed bgr8') == ('jpeg', 'bgr8')
    assert frames.compressed_format('mono16; png compressed ') == ('png', 'mono16')
    assert frames.compressed_format('png') == ('png', None)
    # TIFF (the plugin's third format) keeps the message's own pixels and encoding.
    tiff = cv2.imencode('.tiff', rgb)[1].tobytes()      # rgb8 bytes, as OpenCV stores a Mat
    assert frames.compressed_size(tiff) is None
    assert np.array_equal(frames.compressed_to_rgb('rgb8; tiff compressed ', tiff), rgb)


def test_jpeg_with_large_metadata_or_padding_decodes():
    text, jpeg = frames.to_compressed(scene(), 'rgb8', 'jpeg')
    app = b'\xff\xe1' + struct.pack('>H', 65000) + bytes(64998)     # EXIF-sized segments
    big = jpeg[:2] + 3 * app + jpeg[2:]
    assert frames.compressed_size(big) == (W, H)
    reference = frames.compressed_to_rgb(text, jpeg)
    assert np.array_equal(frames.compressed_to_rgb(text, big), reference)
    # A capture buffer padded after the image's end (MJPEG cameras): the image still decodes.
    assert np.array_equal(frames.compressed_to_rgb(text, jpeg + bytes(4096)), reference)


@pytest.mark.parametrize('text', ['16UC1; compressedDepth png', '32FC1; compressedDepth rvl',
                                  '16UC1; compressedDepth', 'compressedDepth'])
def test_compressed_depth_is_refused(text):
    png = cv2.imencode('.png', np.zeros((4, 4), np.uint16))[1].tobytes()
    with pytest.raises(frames.UnsupportedEncoding, match='compressedDepth'):
        frames.compressed_to_rgb(text, png)


@pytest.mark.parametrize('text', ['h264', '', 'rgb8; webp compressed bgr8',
                                  'rgb8; jpeg bgr8', 'nv21; png compressed ',
                                  'rgb8; jpeg compressed nv21'])
def test_unknown_compressed_formats_are_refused(text):
    png = cv2.imencode('.png', scene())[1].tobytes()
    with pytest.raises(frames.UnsupportedEncoding, match='unsupported compressed format'):
        frames.compressed_to_rgb(text, png)


def _png_header(width, height):
    ihdr = struct.pack('>IIBBBBB', width, height, 8, 2, 0, 0, 0)
    chunk = b'IHDR' + ihdr
    return (b'\x89PNG\r\n\x1a\n' + struct.pack('>I', len(ihdr)) + chunk
            + struct.pack('>I', zlib.crc32(chunk)))


def test_corrupt_compressed_data_are_refused_clearly():
    text, jpeg = frames.to_compressed(scene(), 'rgb8', 'jpeg')
    _, png = frames.to_compressed(scene(), 'rgb8', 'png')
    rng = np.random.default_rng(0)
    corrupt = {'empty': b'', 'random bytes': rng.bytes(2000),
               'truncated jpeg': jpeg[:len(jpeg) // 2], 'truncated png': png[:len(png) // 2],
               'jpeg header only': jpeg[:200], 'png header only': _png_header(W, H),
               'huge png': _png_header(100_000, 100_000) + rng.bytes(100)}
    for what, data in corrupt.items():
        with pytest.raises(ValueError) as refused:
            frames.compressed_to_rgb(text, data)
        assert not isinstance(refused.value, frames.UnsupportedEncoding), what
        assert 'compressed image' in str(refused.value), what
    with pytest.raises(ValueError, match='more than'):
        frames.compressed_to_rgb('png', corrupt['huge png'])
    # Channels that do not fit the format.
    with pytest.raises(ValueError, match=r'3 channel\(s\) decoded, mono16 has 1'):
        frames.compressed_to_rgb('mono16; png compressed ', png)
    with pytest.raises(ValueError, match='JPEG data'):
        frames.compressed_size(b'\xff\xd8\x00\x00\x00\x00')


def test_to_compressed_refuses_what_the_plugin_cannot_send():
    with pytest.raises(ValueError, match='png compression of yuv422'):
        frames.to_compressed(scene(), 'yuv422', 'png')
    with pytest.raises(ValueError, match='png compression of 32FC1'):
        frames.to_compressed(scene(), '32FC1', 'png')
    with pytest.raises(ValueError, match='jpeg | png'):
        frames.to_compressed(scene(), 'rgb8', 'tiff')


# --- the stand-in camera's frames through the bridge's table view ---------------------------

@pytest.fixture(scope='module')
def stand_in_frame():
    """Return (camera, rendered RGB frame, its view) of the object arrangement at its start."""
    from raed_ros.cell import live, stand_in_camera
    camera = stand_in_camera.CameraModel()
    cell = live.LiveCell('object_arrangement', stochasticity=1.0, seed=5)
    links, objects = cell.scene()
    rgb = stand_in_camera.render(camera, links, objects, cell.spec.n_objects)
    cell.close()
    return camera, rgb, stand_in.default_view('object_arrangement', camera)


@pytest.mark.parametrize('encoding', ['bgr8', 'rgba16', 'yuv422', 'yuyv', 'bayer_rggb8',
                                      'bayer_bggr8', 'bayer_gbrg8', 'bayer_grbg8',
                                      'bayer_rggb16', 'jpeg', 'png'])
def test_stand_in_frames_segment_as_rgb8_does(stand_in_frame, encoding):
    camera, rgb, view = stand_in_frame
    if encoding in ('jpeg', 'png'):
        decoded = frames.compressed_to_rgb(*frames.to_compressed(rgb, 'rgb8', encoding))
    else:
        data, step = frames.from_rgb(rgb, encoding)
        decoded = frames.to_rgb(camera.height, camera.width, encoding, 0, step, data)
    expected, seen = view.top_view(rgb), view.top_view(decoded)
    # The objects' centroids within 0.01 table units (a top-view pixel is ~0.02).
    assert np.abs(view.centroids(seen) - view.centroids(expected)).max() < 0.01
    truth, observation = view.observation(expected) > 0.5, view.observation(seen) > 0.5
    assert (truth & observation).sum() / (truth | observation).sum() > 0.95
