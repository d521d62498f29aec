"""
What the search needs from a representation learner, as a protocol.

AURORA (:class:`raed_ros.aurora.Aurora`) calls only these methods, so any object
that has them can replace the paper's networks without a change to the search:
a pretrained image encoder on the real cell, a PCA, a fixed projection. The four
methods of the paper implement it in :mod:`raed_ros.models.representation`.
"""

from typing import Protocol, runtime_checkable


@runtime_checkable
class FitReport(Protocol):
    """
    What one ``fit`` did; the run's metrics.csv records these fields.

    :class:`raed_ros.models.TrainReport` is the networks' report. A learner may
    return any object with these attributes (the recorder reads them with
    defaults, so a bare learner may also return a dict or None).
    """

    epochs: int               # passes over the data (1 for a closed-form fit)
    train_loss: float         # final training loss; nan when there is none
    val_loss: float           # final validation error; nan without validation
    stopped_early: bool
    seconds: float

    def to_dict(self):
        """Return the report as plain JSON-able values."""


@runtime_checkable
class Representation(Protocol):
    """
    A learner that gives each controller its behavioural descriptor (BD).

    Arrays: ``controllers`` (N, D) float32 in [0, 1], ``observations``
    (N, 40, 40) float32 in [0, 1]; both are always passed, a learner uses what it
    needs (the AE the images, RAED the controllers).
    """

    def fit(self, controllers, observations):
        """Learn from the collection; return a :class:`FitReport`."""

    def encode(self, controllers, observations):
        """
        Return the BDs, (N, d) float.

        Must be a function of each sample alone (not of the other samples passed
        with it) and reproducible: the search's outcome for a seed depends on it.
        """

    def predict(self, controllers, observations):
        """Return what the learner expects to see, (N, 40, 40) in [0, 1]."""

    def state_dict(self):
        """Return the whole state (numpy / torch / builtins) for checkpoints."""

    def load_state_dict(self, state):
        """Restore :meth:`state_dict`, so a resumed search continues identically."""

    def save(self, path):
        """Write the learner to ``path`` (a run's model.pt)."""

    @classmethod
    def load(cls, path):
        """
        Read a file written by :meth:`save`.

        The protocol's own ``load`` reads the paper's networks (any of the four
        methods), so ``Representation.load(run_dir / 'model.pt')`` opens a run's
        model; a learner of one's own defines its own.
        """
        from raed_ros.models.representation import NetworkRepresentation
        return NetworkRepresentation.load(path)


# What Aurora calls during a search (predict / save are for the run's files).
SEARCH_METHODS = ('fit', 'encode', 'state_dict', 'load_state_dict')


def missing_methods(learner, names=SEARCH_METHODS):
    """Return the names of ``names`` that ``learner`` does not have as callables."""
    return [name for name in names if not callable(getattr(learner, name, None))]
