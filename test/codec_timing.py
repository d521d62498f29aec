"""
Per-message encode / decode time of the episode messages: our codec against rclpy's.

Run: ``.venv/bin/python test/codec_timing.py``. Prints one JSON line per
message kind (microseconds per message, best of five rounds) and a summary
line; docs/DESIGN.md ("The codec") quotes its figures. Not a test: timings
are figures, and tests never assert them.
"""

import json
import timeit

import numpy as np
from raed_ros.cell import Distraction, draw_distraction, GroundTruth, Simulator
from raed_ros.nodes import convert
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image, JointState, PointCloud2

ROUNDS = 5
CHUNK = 32


def best_us(function, number):
    """Return the best time of ``function()`` over ROUNDS rounds, in microseconds."""
    return min(timeit.repeat(function, number=number, repeat=ROUNDS)) / number * 1e6


def samples():
    """Return ``{kind: (encode, decode, typed message type, typed message)}``."""
    distractions = [draw_distraction('air_hockey', 1.0, 0, e) for e in range(CHUNK)]
    with Simulator('air_hockey', workers=0) as sim:
        episodes = sim.evaluate(np.random.default_rng(0).random((CHUNK, 4)), distractions)
    controller = np.full(4, 0.3)
    observation = episodes[0].observation
    truths = [(e, episode.ground_truth) for e, episode in enumerate(episodes)]
    verdicts = list(enumerate(distractions))
    raw = {
        'joint_state': (lambda: convert.controller_to_joint_state_bytes(controller, 7),
                        lambda d: convert.joint_state_to_controller(d, 4), JointState,
                        convert.controller_to_joint_state(controller, 7)),
        'image': (lambda: convert.observation_to_image_bytes(observation, 7, 'camera'),
                  convert.image_to_observation, Image,
                  convert.observation_to_image(observation, 7, 'camera')),
        'cloud_32': (lambda: convert.ground_truths_to_cloud_bytes(truths, 'table'),
                     lambda d: convert.cloud_to_ground_truths(d, GroundTruth), PointCloud2,
                     convert.ground_truths_to_cloud(truths, 'table')),
        'verdicts_32': (lambda: convert.distractions_to_message_bytes(verdicts, 'table'),
                        lambda d: convert.message_to_distractions(d, Distraction), None,
                        convert.distractions_to_message(verdicts, 'table')),
    }
    return raw


def main():
    """Print the timings as JSON lines."""
    summary = {}
    for kind, (encode, decode, _, typed) in samples().items():
        data = encode()
        number = 2000 if kind in ('joint_state', 'image') else 200
        figures = {
            'encode_us': best_us(encode, number),
            'decode_us': best_us(lambda: decode(data), number),
            'rclpy_serialize_us': best_us(lambda: serialize_message(typed), number),
            'rclpy_deserialize_us': best_us(lambda: deserialize_message(data, type(typed)),
                                            number),
        }
        figures = {k: round(v, 2) for k, v in figures.items()}
        print(json.dumps({kind: figures}))
        summary[kind] = figures
    print(json.dumps({'summary': summary}))


if __name__ == '__main__':
    main()
