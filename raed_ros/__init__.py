"""
raed_ros: distraction-robust behaviour representations in a simulated robot cell.

The core (``raed_ros.cell``, ``raed_ros.models``, ``raed_ros.aurora``) is plain
Python with no ROS import; ``raed_ros.nodes`` holds the thin ROS 2 adapters.

Importing the package sets ``GOMP_SPINCOUNT=10000`` unless the environment has
it, before torch is imported (libgomp, torch's OpenMP runtime on Linux, reads it
once, at load; child processes inherit it). By default a thread waiting at the
end of a parallel region spins 300000 times before it sleeps, which is right on
cores of its own and ruinous on cores shared with other work: with two busy
processes beside a 2-thread training on 2 cores, the spinning thread holds a
core the thread it waits for needs. Measured (``docs/data/bench/omp_spin.py``,
docs/MODELS.md): 10000 trains as fast on a quiet machine and up to ~2.5x
faster on a loaded one.
"""

import os

os.environ.setdefault('GOMP_SPINCOUNT', '10000')

__version__ = '0.1.0'
