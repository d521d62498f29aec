"""
AURORA's unstructured collection and its novelty rule.

A candidate joins when the distance from its BD to the nearest BD already in
the collection exceeds the threshold L (Algorithm 1, ADD). Candidates of one
batch are tried one after another, so each competes with those accepted before
it. The distances are computed with numpy against the whole collection at once
(exact per-axis differences, so identical BDs are exactly 0 apart); only the
competition inside a chunk of candidates is a Python loop, and it only does
work for the candidates it accepts.
"""

import numpy as np

# Candidates compared at once against the accepted set during a rebuild: large
# enough to amortise numpy calls, small enough that the (chunk x N) matrix stays
# a few MB at N = 8000.
REBUILD_CHUNK = 256


def squared_distances(points, others):
    """Return the (len(points), len(others)) matrix of squared Euclidean distances."""
    total = np.zeros((len(points), len(others)))
    for axis in range(points.shape[1]):
        difference = points[:, axis, None] - others[None, :, axis]
        total += difference * difference
    return total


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
    if len(members):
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
        data = {name: self[name] for name in self._data}
        data['bds'] = bds
        self._data = {}
        self._size = 0
        self._append({name: value[kept] for name, value in data.items()})
        return kept

    def _append(self, rows):
        count = len(rows['bds'])
        if not self._data:
            self._data = {name: np.empty((max(count, 16),) + np.shape(value)[1:],
                                         dtype=np.asarray(value).dtype)
                          for name, value in rows.items()}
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
            collection._append({name: np.asarray(value) for name, value in arrays.items()})
        return collection
