"""
Per-message encode / decode time of the episode messages: our codec against rclpy's.

Run: ``.venv/bin/python test/codec_timing.py``. Prints one JSON line per
message kind (microseconds per message, best of five rounds) and a summary
line; docs/DESIGN.md ("The codec") quotes its figures. Not a test: timings
are figures, and tests never assert them.
"""

import json
import time
import timeit

import numpy as np
from raed_ros.cell import Distraction, draw_distraction, GroundTruth, Simulator
from raed_ros.nodes import convert, wire
from rclpy.serialization import deserialize_message, serialize_message

ROUNDS = 5
CHUNK = 32


def best_us(function, number):
    """
    Return the best CPU time of ``function()`` over ROUNDS rounds, in microseconds.

    CPU time of this process (``time.process_time``), not wall time: on a
    shared, loaded machine the wall clock also counts the waits for a core.
    """
    return min(timeit.repeat(function, number=number, repeat=ROUNDS,
                             timer=time.process_time)) / number * 1e6


def samples():
    """Return ``{kind: (encode to bytes, decode, encode to a typed message)}``."""
    distractions = [draw_distraction('air_hockey', 1.0, 0, e) for e in range(CHUNK)]
    with Simulator('air_hockey', workers=0) as sim:
        episodes = sim.evaluate(np.random.default_rng(0).random((CHUNK, 4)), distractions)
    controller = np.full(4, 0.3)
    observation = episodes[0].observation
    truths = [(e, episode.ground_truth) for e, episode in enumerate(episodes)]
    verdicts = list(enumerate(distractions))
    raw = {
        'joint_state': (lambda: convert.controller_to_joint_state_bytes(controller, 7),
                        lambda d: convert.joint_state_to_controller(d, 4),
                        lambda: convert.controller_to_joint_state(controller, 7)),
        'image': (lambda: convert.observation_to_image_bytes(observation, 7, 'camera'),
                  convert.image_to_observation,
                  lambda: convert.observation_to_image(observation, 7, 'camera')),
        'cloud_32': (lambda: convert.ground_truths_to_cloud_bytes(truths, 'table'),
                     lambda d: convert.cloud_to_ground_truths(d, GroundTruth),
                     lambda: convert.ground_truths_to_cloud(truths, 'table')),
        'verdicts_32': (lambda: convert.distractions_to_message_bytes(verdicts, 'table'),
                        lambda d: convert.message_to_distractions(d, Distraction),
                        lambda: convert.distractions_to_message(verdicts, 'table')),
    }
    return raw


def serializer_paths(kind, typed, decode):
    """
    Return ``(encode, decode)`` of ``kind`` through the serializer alone (no fast path).

    What the fast paths of JointState and Image are measured against: the
    same message written from a rosbags message object and read back with
    rosbags' deserializer. None with a wire module that has no serializer.
    """
    if not hasattr(wire, 'serialize') or kind not in ('joint_state', 'image'):
        return None
    import numpy as np
    types = wire.TYPESTORE.types
    stamp = (typed.header.stamp.sec, typed.header.stamp.nanosec)
    typename = wire.JOINT_STATE if kind == 'joint_state' else wire.IMAGE
    if kind == 'joint_state':
        def build():
            return types[typename](header=wire._header(stamp, ''), name=list(typed.name),
                                   position=np.array(typed.position), velocity=np.zeros(0),
                                   effort=np.zeros(0))
    else:
        pixels = np.frombuffer(bytes(typed.data), np.uint8)

        def build():
            return types[typename](header=wire._header(stamp, typed.header.frame_id),
                                   height=typed.height, width=typed.width,
                                   encoding=typed.encoding, is_bigendian=0, step=typed.step,
                                   data=pixels)
    return (lambda: wire.serialize(build(), typename),
            lambda data: decode(wire.deserialize(data, typename)))


def main():
    """Print the timings as JSON lines."""
    summary = {}
    for kind, (encode, decode, typed_encode) in samples().items():
        data = encode()
        typed = typed_encode()
        number = 2000 if kind in ('joint_state', 'image') else 200
        figures = {
            'encode_us': best_us(encode, number),
            'decode_us': best_us(lambda: decode(data), number),
            # The same through rclpy: build the typed message and serialize it;
            # deserialize and decode the typed message.
            'rclpy_encode_us': best_us(lambda: serialize_message(typed_encode()), number),
            'rclpy_decode_us': best_us(lambda: decode(deserialize_message(data, type(typed))),
                                       number),
        }
        alternative = serializer_paths(kind, typed, decode)
        if alternative:
            figures['serializer_encode_us'] = best_us(alternative[0], number)
            figures['serializer_decode_us'] = best_us(lambda: alternative[1](data), number)
        figures = {k: round(v, 2) for k, v in figures.items()}
        print(json.dumps({kind: figures}))
        summary[kind] = figures
    print(json.dumps({'summary': summary}))


if __name__ == '__main__':
    main()
