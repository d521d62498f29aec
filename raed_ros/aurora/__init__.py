"""
AURORA with a learned BD: the ask / tell search, its metrics and its runs.

``Aurora`` is the search (Algorithm 1), ``AuroraConfig`` its Table 1 settings.
The runner (:mod:`raed_ros.aurora.runner`) evaluates batches on the cell and
records a run directory; ``raed run`` is its command line.
"""

from raed_ros.aurora.config import AuroraConfig
from raed_ros.aurora.search import Aurora, Batch, TellReport

__all__ = ['Aurora', 'AuroraConfig', 'Batch', 'TellReport']
