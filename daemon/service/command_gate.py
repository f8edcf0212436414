"""Admission of ground-station commands: bounded, rate limited, expiring, safety verbs first.

Every command query passes ``CommandGate.admit`` on the zenoh thread that received it, before
the asyncio loop sees anything, in this order (cheapest first):

1. the key names one verb (no wildcard), the verb is known;
2. payload size: ``max_payload_bytes`` for ``plan``, ``max_small_payload_bytes`` otherwise;
3. per-client rate (token bucket ``rate_hz``/``burst``, keyed by the client id the query carries
   as its zenoh attachment, else ``"anonymous"``). Safety verbs (abort, land, return, pause)
   are never rate limited. The client id is not authenticated (zenoh does not tell who sent a
   query): the bounded queue below is what holds against a client that changes ids;
4. validation (daemon.wire.commands.parse_command: JSON depth, strict types, unknown fields), then
   the mission state as last published (daemon.service.state.COMMAND_TABLE): a command that cannot
   fit
   it never reaches the loop (the loop checks again, against the state at execution);
5. all clients together: valid commands other than safety verbs within ``total_rate_hz``
   (bucket of one second's worth), so changing client ids cannot flood the loop either;
6. expiry: ``expires_unix`` in the past, or further ahead than ``max_ttl_s``, is refused;
   without one the command expires ``ttl_s`` after its arrival. The deadline is kept on the
   monotonic clock from arrival, so a wall-clock step does not revive a stale command;
7. replays: a ``request_id`` this client's admitted commands named already (the last
   ``request_ids_per_client``, for ``request_id_ttl_s``; daemon.service.seen_requests) is
   refused "duplicate request_id": a replayed command never runs twice;
8. the queue: at most ``queue_max`` commands wait; ordered by priority (abort, land, return,
   pause, then the rest), arrival order within a priority. Full: a command of higher priority
   than the lowest queued displaces that one (which gets the "busy" reply), else it is refused
   "busy".

A refused command is answered at once on the zenoh thread with the reason; the loop only ever
sees valid commands, and drops one whose deadline passed while it waited (``expired``).
Thread-safe: one lock around the buckets and the queue; the clocks are injected.
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from daemon.config import CommandLimits
from daemon.errors import CommandRejected
from daemon.service.seen_requests import SeenRequests
from daemon.service.state import COMMAND_TABLE, REFUSAL_REASONS, VERBS, MissionState
from daemon.wire.commands import Command, parse_command

PRIORITY = {"abort": 0, "land": 1, "return": 2, "pause": 3}
NORMAL_PRIORITY = 5
SAFETY_VERBS = frozenset(PRIORITY)
ANONYMOUS = "anonymous"
MAX_CLIENT_ID_BYTES = 64

# refusal kinds (the reply's ``data.refused``)
BUSY, RATE, INVALID, EXPIRED, STATE = "busy", "rate_limited", "invalid", "expired", "state"
DUPLICATE = "duplicate"


@dataclass
class Ticket:
    """One command from its arrival until it is answered. ``query`` is the transport's handle
    (a zenoh.Query), answered and released by its owner (daemon.service.zenoh_iface)."""

    query: Any
    verb: str
    payload: bytes | None
    t_rx_unix: float
    valid_key: bool = True
    client_id: str = ANONYMOUS
    t_rx_mono: float = 0.0
    command: Command | None = None  # the validated daemon.wire.commands model
    priority: int = NORMAL_PRIORITY
    deadline_mono: float = math.inf
    seq: int = 0
    _answered: bool = field(default=False, repr=False)

    @property
    def request_id(self) -> str | None:
        return None if self.command is None else self.command.request_id


@dataclass(frozen=True)
class Refusal:
    ticket: Ticket
    kind: str
    reason: str


class TokenBucket:
    """``burst`` tokens, refilled at ``rate_hz``; one token per command."""

    def __init__(self, rate_hz: float, burst: int, now_s: float) -> None:
        self.rate_hz, self.burst = rate_hz, float(burst)
        self.tokens, self.t_s = float(burst), now_s

    def take(self, now_s: float) -> bool:
        self.tokens = min(self.burst, self.tokens + (now_s - self.t_s) * self.rate_hz)
        self.t_s = now_s
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


def _fits(verb: str, state: str) -> bool:
    """Can ``verb`` be accepted in ``state``? (True for a state this table does not know.)"""
    try:
        return (MissionState(state), verb) in COMMAND_TABLE
    except ValueError:
        return True


def client_id_of(attachment: bytes | None) -> str:
    """The client id a query carries as its attachment (printable, <= 64 bytes)."""
    if not attachment or len(attachment) > MAX_CLIENT_ID_BYTES:
        return ANONYMOUS
    text = attachment.decode("ascii", errors="replace")
    return text if text.isprintable() else ANONYMOUS


class CommandGate:
    """The admission rules of the module docstring, and the queue the command loop drains."""

    def __init__(self, limits: CommandLimits, mono: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time) -> None:
        self.limits = limits
        self._mono, self._wall = mono, wall
        self._lock = threading.Lock()
        self._heap: list[tuple[int, int, Ticket]] = []
        self._seq = itertools.count(1)
        self._buckets: OrderedDict[str, TokenBucket] = OrderedDict()
        self._total = TokenBucket(limits.total_rate_hz, max(1, round(limits.total_rate_hz)),
                                  mono())
        self._seen = SeenRequests(limits.max_clients, limits.request_ids_per_client,
                                  limits.request_id_ttl_s)
        self.refused: Counter[str] = Counter()  # kind -> count, since the start
        self._unreported: Counter[str] = Counter()

    # ---- zenoh threads --------------------------------------------------------------------
    def admit(self, t: Ticket, state: str) -> list[Refusal]:
        """Validate and queue ``t``; returns the refusals to answer now (``t`` itself, or a
        lower-priority ticket it displaced from a full queue). Empty: ``t`` is queued."""
        lim = self.limits
        with self._lock:
            now = self._mono()
            t.t_rx_mono = now
            if not t.valid_key:
                return [self._refuse(t, INVALID, "not a command key: query cmd/<verb> exactly")]
            if t.verb not in VERBS:
                return [self._refuse(t, INVALID, f"unknown command; known: {', '.join(VERBS)}")]
            t.priority = PRIORITY.get(t.verb, NORMAL_PRIORITY)
            if t.verb not in SAFETY_VERBS and not self._bucket(t.client_id, now).take(now):
                return [self._refuse(t, RATE, f"rate limited: more than {lim.burst} commands "
                                     f"at once or {lim.rate_hz:g}/s from client {t.client_id}")]
        cap = lim.max_payload_bytes if t.verb == "plan" else lim.max_small_payload_bytes
        try:  # outside the lock: the only step whose cost grows with the payload
            t.command = parse_command(t.verb, t.payload, state, cap, lim.max_json_depth)
        except CommandRejected as err:
            with self._lock:
                return [self._refuse(t, INVALID, err.reason)]
        if not _fits(t.verb, state):
            with self._lock:
                return [self._refuse(t, STATE, f"{REFUSAL_REASONS[t.verb]} (state {state})")]
        with self._lock:
            if t.verb not in SAFETY_VERBS and not self._total.take(now):
                return [self._refuse(t, RATE, f"rate limited: more than "
                                     f"{lim.total_rate_hz:g} commands/s from all clients")]
            expired = self._expiry(t, now)
            if expired:
                return [self._refuse(t, EXPIRED, expired)]
            if not self._seen.first(t.client_id, t.request_id, now):
                return [self._refuse(t, DUPLICATE, f"duplicate request_id {t.request_id!r} "
                                     f"from client {t.client_id}: already admitted, not run "
                                     "again")]
            t.seq = next(self._seq)
            if len(self._heap) < lim.queue_max:
                heapq.heappush(self._heap, (t.priority, t.seq, t))
                return []
            worst = max(self._heap)
            if worst[0] <= t.priority:
                self._seen.forget(t.client_id, t.request_id)
                return [self._refuse(t, BUSY, f"busy: {lim.queue_max} commands waiting, "
                                     "try again")]
            self._heap.remove(worst)
            heapq.heapify(self._heap)
            heapq.heappush(self._heap, (t.priority, t.seq, t))
            self._seen.forget(worst[2].client_id, worst[2].request_id)  # it never ran
            return [self._refuse(worst[2], BUSY, f"busy: displaced by {t.verb} from a full "
                                 "queue, try again")]

    def _bucket(self, client_id: str, now: float) -> TokenBucket:
        b = self._buckets.get(client_id)
        if b is None:
            b = self._buckets[client_id] = TokenBucket(self.limits.rate_hz, self.limits.burst,
                                                       now)
            while len(self._buckets) > self.limits.max_clients:
                self._buckets.popitem(last=False)
        else:
            self._buckets.move_to_end(client_id)
        return b

    def _expiry(self, t: Ticket, now_mono: float) -> str | None:
        lim = self.limits
        exp = None if t.command is None else t.command.expires_unix
        if exp is None:
            t.deadline_mono = now_mono + lim.ttl_s
            return None
        ahead = exp - self._wall()
        if ahead <= 0:
            return (f"expired: expires_unix is {-ahead:.1f} s in the past on arrival (delayed, "
                    "replayed, or the client's clock is off)")
        if ahead > lim.max_ttl_s:
            return (f"expires_unix is {ahead:.0f} s ahead, more than {lim.max_ttl_s:g} s "
                    "(check the client's clock)")
        t.deadline_mono = now_mono + ahead
        return None

    def _refuse(self, t: Ticket, kind: str, reason: str) -> Refusal:
        self.refused[kind] += 1
        self._unreported[kind] += 1
        return Refusal(t, kind, reason)

    # ---- the loop -------------------------------------------------------------------------
    def pop(self) -> Ticket | None:
        """The next command to run (highest priority, then oldest), or None."""
        with self._lock:
            return heapq.heappop(self._heap)[2] if self._heap else None

    def stale(self, t: Ticket) -> str | None:
        """Why ``t`` must be dropped unexecuted now (its deadline passed while queued)."""
        now = self._mono()
        if now <= t.deadline_mono:
            return None
        with self._lock:
            self.refused[EXPIRED] += 1
            self._unreported[EXPIRED] += 1
        return f"expired: waited {now - t.t_rx_mono:.1f} s in the queue, past its expiry"

    def drain(self) -> list[Ticket]:
        with self._lock:
            out = [x[2] for x in sorted(self._heap)]
            self._heap.clear()
            return out

    def queued(self) -> int:
        with self._lock:
            return len(self._heap)

    def refused_totals(self) -> dict[str, int]:
        with self._lock:
            return dict(self.refused)

    def take_unreported(self) -> dict[str, int]:
        """Refusals counted since the previous call (for one summary event, not one each)."""
        with self._lock:
            out, self._unreported = dict(self._unreported), Counter()
            return out
