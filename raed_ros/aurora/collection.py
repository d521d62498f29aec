"""
AURORA's unstructured collection and its novelty rule.

A candidate joins when the distance from its BD to the nearest BD already in
the collection exceeds the threshold L (Algorithm 1, ADD). Candidates of one
batch are tried one after another, so each competes with those accepted before
it. The distances are computed with numpy against the whole collection at once
(exact per-axis differences, so identical BDs are exactly 0 apart); in 2-D
(Table 1) only the members in the 3 x 3 grid cells of side L around each
candidate are measured, which gives the same answer for a fraction of the
work. Only the competition inside a chunk of candidates is a Python loop, and
it only does work for the candidates it accepts.

The search takes its container as an object with the :class:`Container`
methods, so another one (a grid, an archive with a size cap) plugs in through
``Aurora(..., container=...)`` without a change to the search; :class:`Collection`
is the paper's.
"""

from typing import Protocol, runtime_checkable

import numpy as np

# Candidates compared at once against the accepted set during a rebuild: large
# enough to amortise numpy calls, small enough that the (chunk x N) matrix stays
# a few MB at N = 8000.
REBUILD_CHUNK = 256
# Grid cells are this much larger than L so that float rounding in x / cell
# can never put two BDs within L of each other more than one cell apart.
GRID_MARGIN = 1e-6
OFFSETS = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)


def squared_distances(points, others):
    """Return the (len(points), len(others)) matrix of squared Euclidean distances."""
    total = np.zeros((len(points), len(others)))
    for axis in range(points.shape[1]):
        difference = points[:, axis, None] - others[None, :, axis]
        total += difference * difference
    return total


def _cells(points, size):
    return np.floor(points / size).astype(np.int64)


def _near_members(candidates, members, threshold):
    """
    Return which candidates have a member within ``threshold`` (2-D grid search).

    Members are bucketed in square cells a hair larger than the threshold, so
    any member within it lies in the candidate's cell or one of its 8
    neighbours; only those pairs are measured, with the same arithmetic as
    :func:`squared_distances`. Returns None when a grid does not apply (other
    dimensionality, or a threshold so small that cell indices would overflow).
    """
    if candidates.shape[1] != 2 or not threshold > 0.0:
        return None
    size = threshold * (1.0 + GRID_MARGIN)
    low = np.minimum(candidates.min(axis=0), members.min(axis=0))
    high = np.maximum(candidates.max(axis=0), members.max(axis=0))
    span = np.floor((high - low) / size) + 3
    if not np.isfinite(span).all() or span[0] * span[1] > 2.0 ** 60:
        return None
    stride = int(span[1])
    member_cells = _cells(members - low, size) + 1
    member_keys = member_cells[:, 0] * stride + member_cells[:, 1]
    order = np.argsort(member_keys, kind='stable')
    keys, starts, counts = np.unique(member_keys[order], return_index=True, return_counts=True)
    candidate_cells = _cells(candidates - low, size) + 1
    neighbours = (candidate_cells[:, 0, None] + OFFSETS[None, :, 0]) * stride \
        + candidate_cells[:, 1, None] + OFFSETS[None, :, 1]
    slot = np.clip(np.searchsorted(keys, neighbours), 0, len(keys) - 1)
    found = keys[slot] == neighbours
    pair_counts = np.where(found, counts[slot], 0).ravel()
    total = int(pair_counts.sum())
    near = np.zeros(len(candidates), dtype=bool)
    if total == 0:
        return near
    owner = np.repeat(np.repeat(np.arange(len(candidates)), len(OFFSETS)), pair_counts)
    first = np.repeat(np.where(found, starts[slot], 0).ravel(), pair_counts)
    ends = np.cumsum(pair_counts)
    within_run = np.arange(total) - np.repeat(ends - pair_counts, pair_counts)
    partner = order[first + within_run]
    difference = candidates[owner, 0] - members[partner, 0]
    distance = difference * difference
    difference = candidates[owner, 1] - members[partner, 1]
    distance += difference * difference
    near[owner[distance <= threshold * threshold]] = True
    return near


def novel_mask(candidates, members, threshold):
    """
    Return which candidates ADD accepts, trying them in order.

    ``members`` are the BDs already in the collection; a candidate is accepted
    when it is farther than ``threshold`` from every member and from every
    candidate accepted before it.
    """
    candidates = np.asarray(candidates, dtype=np.float64)
    members = np.asarray(members, dtype=np.float64)
    limit = float(threshold) ** 2
    blocked = np.zeros(len(candidates), dtype=bool)
    if len(members) and len(candidates):
        blocked = _near_members(candidates, members, float(threshold))
        if blocked is None:
            blocked = squared_distances(candidates, members).min(axis=1) <= limit
    within = squared_distances(candidates, candidates) <= limit
    accepted = np.zeros(len(candidates), dtype=bool)
    for index in np.flatnonzero(~blocked):
        if blocked[index]:
            continue
        accepted[index] = True
        blocked |= within[index]
    return accepted


def rebuild_mask(bds, threshold, chunk=REBUILD_CHUNK):
    """
    Return which of ``bds`` survive being re-added, in order, to an empty collection.

    Equivalent to calling :func:`novel_mask` one BD at a time, but the distance
    to the already re-added members is computed a chunk at a time.
    """
    bds = np.asarray(bds, dtype=np.float64)
    kept = np.zeros(len(bds), dtype=bool)
    accepted = np.empty_like(bds)
    count = 0
    for start in range(0, len(bds), chunk):
        block = bds[start:start + chunk]
        mask = novel_mask(block, accepted[:count], threshold)
        kept[start:start + chunk] = mask
        new = block[mask]
        accepted[count:count + len(new)] = new
        count += len(new)
    return kept


@runtime_checkable
class Container(Protocol):
    """
    What the search asks of a container of members.

    A member is one row of named arrays (``controllers``, ``observations``,
    ``bds``, ``episode_ids`` and the ground truth of
    :func:`raed_ros.aurora.ground_truth.stack`); the search reads fields by
    name, the metrics and the run files read all of them.
    """

    def __len__(self):
        """Return the number of members."""

    def __getitem__(self, name):
        """Return field ``name`` of every member, in member order."""

    def get(self, name, default=None):
        """Return field ``name``, or ``default`` when there is no such field yet."""

    def add(self, threshold, members):
        """Try to add ``members`` (dict of equal-length arrays); return the mask accepted."""

    def rebuild(self, bds, threshold):
        """Give every member its new BD and keep those still novel; return the mask kept."""

    def arrays(self):
        """Return a dict of copies of every field (checkpoints, collection.npz)."""

    @classmethod
    def from_arrays(cls, arrays):
        """Rebuild a container from :meth:`arrays` output (a resumed search)."""


class Collection:
    """
    The members of an AURORA collection, stored as growing numpy arrays.

    Each member has the same named fields (``controllers``, ``observations``,
    ``bds``, ``episode_ids`` and the ground-truth arrays); the field shapes are
    fixed by the first add. Arrays grow by doubling, so an add of 256 into
    8000 copies nothing but the new rows.
    """

    def __init__(self):
        """Start empty; the fields appear with the first add."""
        self._data = {}
        self._size = 0

    def __len__(self):
        """Return the number of members."""
        return self._size

    @property
    def fields(self):
        """Return the names of the per-member arrays."""
        return tuple(self._data)

    def __getitem__(self, name):
        """Return field ``name`` of every member (a view: do not modify it)."""
        return self._data[name][:self._size]

    def get(self, name, default=None):
        """Return field ``name`` or ``default`` when the collection has no such field."""
        return self[name] if name in self._data else default

    def add(self, threshold, members):
        """
        Try to add candidate ``members`` (dict of equal-length arrays, with ``bds``).

        Returns the boolean mask of the candidates accepted, in their order.
        """
        bds = np.asarray(members['bds'], dtype=np.float64)
        mask = novel_mask(bds, self.get('bds', np.zeros((0, bds.shape[1]))), threshold)
        self._append({name: np.asarray(value)[mask] for name, value in members.items()})
        return mask

    def rebuild(self, bds, threshold):
        """
        Give every member its new BD and re-add all of them in order (Alg. 1, 11-13).

        Members that are no longer novel at ``threshold`` are removed. Returns the
        boolean mask of the members kept, indexed by their order before.
        """
        bds = np.asarray(bds, dtype=np.float64)
        if len(bds) != self._size:
            raise ValueError(f'rebuild: got {len(bds)} BDs for {self._size} members')
        kept = rebuild_mask(bds, threshold)
        count = int(kept.sum())
        for name, array in self._data.items():
            source = bds if name == 'bds' else array[:self._size]
            array[:count] = source[kept]
        self._size = count
        return kept

    def _reserve(self, rows, capacity):
        self._data = {name: np.empty((max(capacity, 16),) + np.shape(value)[1:],
                                     dtype=np.asarray(value).dtype)
                      for name, value in rows.items()}

    def _append(self, rows):
        count = len(rows['bds'])
        if not self._data:
            self._reserve(rows, count)
        if set(rows) != set(self._data):
            raise ValueError(f'collection fields {sorted(rows)} != {sorted(self._data)}')
        needed = self._size + count
        capacity = len(next(iter(self._data.values())))
        if needed > capacity:
            capacity = max(needed, 2 * capacity)
            for name, array in self._data.items():
                grown = np.empty((capacity,) + array.shape[1:], dtype=array.dtype)
                grown[:self._size] = array[:self._size]
                self._data[name] = grown
        for name, value in rows.items():
            self._data[name][self._size:needed] = value
        self._size = needed

    def arrays(self):
        """Return a dict of copies of every field (for checkpoints and npz files)."""
        return {name: self[name].copy() for name in self._data}

    @classmethod
    def from_arrays(cls, arrays):
        """Rebuild a collection from :meth:`arrays` output (order preserved)."""
        collection = cls()
        if arrays and len(next(iter(arrays.values()))):
            rows = {name: np.asarray(value) for name, value in arrays.items()}
            # Room to grow, as a collection built by adds would have.
            collection._reserve(rows, 2 * len(rows['bds']))
            collection._append(rows)
        return collection
