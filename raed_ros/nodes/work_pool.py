"""
aurora_node's view of the simulators that pull work: who may take how many episodes.

Plain bookkeeping (no rclpy), so it is tested without a graph. Each simulator
announces on ``work_requests`` its name, the commands addressed to it that it
has taken, and its free capacity; its credit is that capacity less the
commands sent to it that it has not taken yet (still in transit). Episodes go
out a chunk at a time per simulator in turn, so simulators that ask together
share a batch, and one that finishes sooner asks, and gets, more. A simulator
silent for longer than its deadline (``factor`` x its announced median chunk
time, never less than ``floor_s``) is lost, and so is one whose node name
comes back under a new name (respawned): its outstanding episodes are handed
back for re-sending.

Liveness is finishing episodes, not sending heartbeats: a simulator that holds
episodes longer than its deadline (the larger of the announced chunk time
and the wait it has measurably needed so far, times ``factor``) misses: they
are taken back and handed out again, to the others first (a simulator ignores
a copy of an episode it holds, and the distraction node answers the copy: a
restarted distraction node gets the verdicts it missed). After
``max_misses`` misses in a row (no episode finished in between) it is dropped
for the run: it keeps asking, and is never sent work again. A simulator that
says its late episodes wait for distraction verdicts (``waiting``) does not
miss: the distraction node is what is lost.

What a work request says is someone else's word, so it is bounded: the
numbers are clamped to :data:`LIMITS` (:func:`clamp_request`), the table holds
at most ``max_simulators`` identities, and a lost simulator is forgotten after
``forget_s`` (a flood of made-up identities cannot grow the node or slow the
hand-out, which walks the table).
"""

import dataclasses
import math
import time

# The bounds a work request's numbers are clamped to (docs/INTERFACES.md).
LIMITS = {'capacity': (0, 4096), 'chunk_size': (1, 4096), 'chunk_s': (0.0, 600.0),
          'taken': (0, 2 ** 53), 'waiting': (0, 2 ** 20)}
MAX_IDENTITY = 256          # characters of a simulator's name
MAX_SIMULATORS = 64         # identities known at once
FORGET_LOST_S = 300.0       # a lost simulator is forgotten this long after its last request
MAX_MISSES = 3              # deadlines missed in a row before a simulator is dropped


def clamp_request(taken, capacity, chunk_size, chunk_s):
    """
    Return the work request's numbers clamped to :data:`LIMITS`; ValueError if unusable.

    A chunk time that is no finite number (``inf``, ``nan``) is refused: it
    would make the simulator's deadline endless.
    """
    if not math.isfinite(chunk_s):
        raise ValueError(f'chunk_s {chunk_s!r} is not a finite number')
    values = {'taken': taken, 'capacity': capacity, 'chunk_size': chunk_size,
              'chunk_s': chunk_s}
    for name in values:
        low, high = LIMITS[name]
        if values[name] < 0:
            raise ValueError(f'{name} {values[name]!r} is negative')
        values[name] = min(max(values[name], low), high)
    return values['taken'], values['capacity'], values['chunk_size'], values['chunk_s']


def clamp_waiting(waiting):
    """Return a work request's count of episodes waiting for verdicts, clamped; ValueError."""
    if waiting < 0:
        raise ValueError(f'waiting {waiting!r} is negative')
    return min(waiting, LIMITS['waiting'][1])


@dataclasses.dataclass
class Simulator:
    """One simulator as its work requests describe it."""

    identity: str           # node name#host:pid, the frame_id its commands carry
    node: str               # the node's name (a respawned simulator keeps it)
    last_seen: float
    taken: int = 0          # commands addressed to it that it has received
    capacity: int = 0       # more episodes it asks for (at its last request)
    chunk_size: int = 1
    chunk_s: float = 0.0    # its median chunk wall time
    sent: int = 0           # commands addressed to it
    lost: bool = False
    dropped: bool = False   # missed max_misses deadlines in a row: no work for the run
    misses: int = 0         # deadlines missed since it last finished an episode
    waited_s: float = 0.0   # the longest an episode it finished waited there
    waiting: int = 0        # episodes it holds that wait for a distraction verdict
    out: dict = dataclasses.field(default_factory=dict)   # episode id -> last send time

    def credit(self):
        """Return how many episodes it can be sent now."""
        if self.lost or self.dropped:
            return 0
        return max(0, self.capacity - (self.sent - self.taken))


class WorkPool:
    """The simulators of the domain and the episodes each one holds."""

    def __init__(self, floor_s=5.0, factor=10.0, clock=time.monotonic,
                 max_simulators=MAX_SIMULATORS, forget_s=FORGET_LOST_S, max_misses=MAX_MISSES):
        """Lose a simulator silent for ``factor`` x its chunk time, at least ``floor_s``."""
        self.floor_s, self.factor, self.clock = floor_s, factor, clock
        self.max_simulators, self.forget_s = max_simulators, forget_s
        self.max_misses = max_misses
        self.simulators = {}     # identity -> Simulator
        self.refused = 0         # requests of new identities refused: the table was full

    def deadline(self, simulator):
        """
        Return the silence (and episode wait) after which ``simulator`` counts as lost.

        From the measured pace: ``factor`` x its announced chunk time, or twice
        the longest wait an episode it finished has had (a simulator with a
        deep queue is slower per episode than its chunk time), never below
        ``floor_s``.
        """
        return max(self.floor_s, self.factor * simulator.chunk_s, 2.0 * simulator.waited_s)

    def live(self):
        """Return the simulators not lost or dropped, in the order they first asked."""
        return [s for s in self.simulators.values() if not s.lost and not s.dropped]

    def all_dropped(self):
        """Return True when simulators were known and every one of them is dropped."""
        return bool(self.simulators) and all(s.dropped for s in self.simulators.values())

    def announce(self, identity, node, taken, capacity, chunk_size=1, chunk_s=0.0, waiting=0):
        """
        Record a work request; return ``[(lost simulator, its episodes)]``.

        A new name for a node that is already known means that node was
        restarted: the old one is lost at once.
        """
        now = self.clock()
        losses = []
        simulator = self.simulators.get(identity)
        if simulator is None:
            self.prune()
            if len(self.simulators) >= self.max_simulators:
                self.refused += 1
                return losses
            for other in self.live():
                if other.node == node:
                    losses.append(self.lose(other))
            simulator = self.simulators[identity] = Simulator(identity, node, now)
        if not simulator.dropped:
            simulator.lost = False
        simulator.last_seen, simulator.taken, simulator.capacity = now, taken, capacity
        simulator.chunk_size, simulator.chunk_s = max(1, chunk_size), max(0.0, chunk_s)
        simulator.waiting = max(0, waiting)
        return losses

    def prune(self):
        """Forget the lost simulators silent for longer than ``forget_s`` (nothing is out)."""
        now = self.clock()
        for identity in [i for i, s in self.simulators.items()
                         if s.lost and now - s.last_seen > self.forget_s]:
            del self.simulators[identity]
        if len(self.simulators) >= self.max_simulators:
            # Still full: the lost ones go first, oldest first (live ones stay).
            lost = sorted((s for s in self.simulators.values() if s.lost),
                          key=lambda s: s.last_seen)
            for simulator in lost[:len(self.simulators) - self.max_simulators + 1]:
                del self.simulators[simulator.identity]

    def lose(self, simulator):
        """Mark ``simulator`` lost; return it with the episodes it held (to send elsewhere)."""
        simulator.lost = True
        episodes = sorted(simulator.out)
        simulator.out.clear()
        return simulator, episodes

    def check_lost(self):
        """Return ``[(simulator, its episodes)]`` for each simulator silent past its deadline."""
        now = self.clock()
        return [self.lose(s) for s in self.live()
                if now - s.last_seen > self.deadline(s)]

    def overdue(self):
        """
        Return ``[(simulator, episodes, dropped)]``: episodes out past its deadline, taken back.

        Each such simulator misses once; ``dropped`` is True when that was its
        ``max_misses``-th miss in a row: it gets no more work this run.
        """
        now = self.clock()
        late = []
        for simulator in self.live():
            deadline = self.deadline(simulator)
            episodes = []
            # ``out`` is in order of sending (see sent), so the late ones lead it.
            for episode_id, sent in simulator.out.items():
                if now - sent <= deadline:
                    break
                episodes.append(episode_id)
            if episodes:
                for episode_id in episodes:
                    del simulator.out[episode_id]
                if simulator.waiting:
                    # It waits for verdicts (a distraction node lost): not its fault; the
                    # copies sent again make the restarted distraction node answer.
                    late.append((simulator, sorted(episodes), False))
                    continue
                simulator.misses += 1
                if simulator.misses >= self.max_misses:
                    simulator.dropped = True
                    episodes = sorted(set(episodes) | set(simulator.out))
                    simulator.out.clear()
                late.append((simulator, sorted(episodes), simulator.dropped))
        return late

    def sent(self, simulator, episode_id):
        """Note one command addressed to ``simulator`` (``out`` stays in order of sending)."""
        simulator.sent += 1
        simulator.out.pop(episode_id, None)
        simulator.out[episode_id] = self.clock()

    def assign(self, queue):
        """
        Take episodes off the front of ``queue`` (a list); return ``[(episode, simulator)]``.

        In turns of at most one chunk per simulator while any has credit.
        """
        assigned = []
        while queue:
            given = 0
            for simulator in self.live():
                take = min(simulator.credit(), simulator.chunk_size, len(queue))
                for episode_id in queue[:take]:
                    assigned.append((episode_id, simulator))
                    self.sent(simulator, episode_id)
                del queue[:take]
                given += take
            if not given:
                break
        return assigned

    def finished(self, episode_id):
        """Forget an episode whose results are in, wherever it was; its holder is alive."""
        now = self.clock()
        for simulator in self.simulators.values():
            sent = simulator.out.pop(episode_id, None)
            if sent is not None:
                simulator.misses = 0
                simulator.waited_s = max(simulator.waited_s, now - sent)

    def clear(self):
        """Forget every outstanding episode (a batch ended)."""
        for simulator in self.simulators.values():
            simulator.out.clear()
