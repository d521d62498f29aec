"""
The physics choices the paper leaves open, as one dataclass of ROS-friendly fields.

Every number the paper fixes (Table 5) comes from :mod:`raed_ros.paper`; what
it does not fix lives here with the reason for the default. Fields are typed
``int`` / ``float`` / ``bool`` / ``str`` only, so that the nodes can expose them
as ROS parameters (``cell.hz`` ...).
"""

import dataclasses
import math

from raed_ros import paper

# The air-hockey presets' servo gain (config/*air_hockey.yaml, config/default.yaml):
# the lab's AURORA air-hockey arm sets motor speed = 0.3 x angle error, and at 0.3 the
# scene matches the paper's description (limited variability of the non-random
# puck's trajectories, table areas frequented mostly by the random puck; measured by
# `raed bench scene`, docs/CELL.md). Too slow for the object arrangement's 5 s stages.
AIR_HOCKEY_SERVO_GAIN = 0.3


@dataclasses.dataclass(frozen=True)
class CellConfig:
    """Open simulation choices; every default is the one documented in docs/CELL.md."""

    # Physics steps per simulated second. The paper does not give Box2D's step;
    # the prototype used 100 Hz: the 0.03-thick arm segments move at most
    # ~0.05 per step at full servo speed, so no tunnelling, and 10 s = 1000 steps.
    hz: int = 100
    # Servo: motor speed = gain x angle error (rad/s per rad). Gain 5 settles a
    # free joint in ~1 s; 1 is too slow for a 5 s stage (docs/CELL.md). This default
    # is the object arrangement's; the air-hockey presets set AIR_HOCKEY_SERVO_GAIN.
    servo_gain: float = 5.0
    # Constraint / contact solver iterations (Chipmunk's default; Box2D uses 8
    # velocity + 3 position iterations). Fewer iterations change which
    # controllers move an object, so this is not a speed knob.
    solver_iterations: int = 10
    # Allowed contact overlap. Box2D's b2_linearSlop is 0.005; pymunk's default
    # 0.1 is bigger than the 0.03-thick arm segments.
    collision_slop: float = 0.005
    # Samples of the non-random puck's trajectory, equally spaced in time at
    # t = k * duration / samples, k = 1..samples (every 0.1 s by default).
    trajectory_samples: int = 100
    # An object of interest "moved" when its largest displacement from its
    # start exceeds this (table units): a tenth of a 0.125-wide pixel, far above
    # solver noise (< 1e-9 for an untouched object).
    moved_threshold: float = 0.0125
    # Whether the arm's links collide with each other (Box2D default for links
    # not joined directly). Off: pymunk multiplies restitutions, so arm-arm
    # contacts would bounce with 0.8 where Box2D gives 0 (docs/CELL.md).
    arm_self_collision: bool = False
    # Step with the compiled loop of raed_ros.cell.native when a C compiler is
    # available (~30% faster). It makes the very same Chipmunk calls, so the
    # outcome is bit-identical either way (test_cell_native.py).
    native_stepping: bool = True
    # Simulated seconds per episode (Table 5, "Simulation Duration").
    duration_s: float = paper.SIMULATION_DURATION_S

    def __post_init__(self):
        """Reject values that would make the simulation meaningless, naming the field."""
        validate_config(self)

    @property
    def dt(self):
        """Seconds per physics step."""
        return 1.0 / self.hz

    @property
    def steps(self):
        """Physics steps per episode."""
        return int(round(self.duration_s * self.hz))


def _positive_number(config, name):
    value = getattr(config, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f'cell.{name}: must be a finite number > 0, got {value!r}')


def _positive_int(config, name):
    value = getattr(config, name)
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValueError(f'cell.{name}: must be an integer > 0, got {value!r}')


def validate_config(config):
    """Raise ValueError naming the ``cell.*`` field when a CellConfig value is invalid."""
    for name in ('hz', 'solver_iterations', 'trajectory_samples'):
        _positive_int(config, name)
    for name in ('servo_gain', 'collision_slop', 'moved_threshold', 'duration_s'):
        _positive_number(config, name)
    for name in ('arm_self_collision', 'native_stepping'):
        if not isinstance(getattr(config, name), bool):
            raise ValueError(f'cell.{name}: must be a bool, got {getattr(config, name)!r}')
    if config.servo_gain * config.dt >= 1.0:
        raise ValueError(f'cell.servo_gain: gain x step must be < 1 for a stable servo, '
                         f'got {config.servo_gain} x {config.dt}')
    steps = config.duration_s * config.hz
    if abs(steps - round(steps)) > 1e-9 or int(round(steps)) % 2:
        raise ValueError(f'cell.hz: duration_s x hz must be an even whole number of steps '
                         f'(two controller stages), got {steps}')
    if int(round(steps)) % config.trajectory_samples or config.trajectory_samples % 2:
        raise ValueError(f'cell.trajectory_samples: must be even (whole samples in each '
                         f'controller stage) and divide the {int(round(steps))} steps of an '
                         f'episode, got {config.trajectory_samples}')
