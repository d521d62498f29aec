"""
What the search needs from a representation learner, as a protocol.

AURORA (:class:`raed_ros.aurora.Aurora`) calls only these methods, so any object
that has them can replace the paper's networks without a change to the search:
a pretrained image encoder on the real cell, a PCA, a fixed projection. The four
methods of the paper implement it in :mod:`raed_ros.models.representation`.

Everything outside ``models/`` (the search, the run recorder, the nodes, the
analyses) uses a learner through this protocol only, plus the optional
:func:`precision`. A learner named by a run config is registered in
:data:`raed_ros.models.registry.LEARNERS` (a plugin does it with
``register_learner``) and built as ``cls(scenario, config=TrainingConfig, seed=int)``.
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
        """
        Write the learner to exactly ``path`` (a run's model.pt), naming its method.

        The file is an ``.npz`` archive with a ``method`` entry or a torch file
        of a dict with a ``'method'`` key (:func:`raed_ros.models.registry.saved_method`),
        so :meth:`load` finds the class that reads it.
        """

    @classmethod
    def load(cls, path):
        """
        Read a file written by :meth:`save`.

        The protocol's own ``load`` reads any registered learner's file: it
        dispatches on the method the file names
        (:func:`raed_ros.models.registry.load`), so
        ``Representation.load(run_dir / 'model.pt')`` opens a run's model,
        whichever learner wrote it. A learner's class defines its own ``load``.
        """
        from raed_ros.models import registry
        return registry.load(path)


# What Aurora calls during a search (predict / save are for the run's files).
SEARCH_METHODS = ('fit', 'encode', 'state_dict', 'load_state_dict')


def missing_methods(learner, names=SEARCH_METHODS):
    """Return the names of ``names`` that ``learner`` does not have as callables."""
    return [name for name in names if not callable(getattr(learner, name, None))]


def precision(learner, last_fit=None):
    """
    Return how ``learner`` computes: ``{'device', 'dtype', 'threads', 'micro_batch'}``.

    The protocol's optional part: a learner with a ``precision(last_fit)``
    method says it (the networks: their device, the dtype their last fit
    trained in, torch threads, samples per forward / backward part of a batch);
    for any other they are None (summary.json).
    """
    describe = getattr(learner, 'precision', None)
    values = dict(describe(last_fit)) if callable(describe) else {}
    return {key: values.get(key) for key in ('device', 'dtype', 'threads', 'micro_batch')}
