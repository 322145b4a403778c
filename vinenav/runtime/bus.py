"""Typed publish/subscribe that services see, over Zenoh or in memory.

A service only ever does::

    pub = bus.publisher(CMD_VEL)
    sub = bus.subscribe(RGBD_TOPIC, cam="front")
    frame = await sub.recv()          # newest frame, decoded; malformed payloads are logged and dropped
    pub.publish(CmdVel(linear_mps=0.5))

``ZenohBus`` carries this over a Zenoh session; ``MemoryBus`` carries it inside one process with
the same encoding, queueing and drop rules, so a service is unit-tested by feeding it messages
and asserting on what it published.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import zenoh

from schemas import (
    CLOCK,
    HEALTH_KEYEXPR,
    WIRE_ENCODING,
    Congestion,
    DecodeError,
    FrameEncoder,
    Message,
    Priority,
    Reliability,
    Topic,
    decode_as,
    health_key,
    lookup,
)
from vinenav.runtime import shm
from vinenav.runtime.alloc import tune_allocator
from vinenav.runtime.clock import Clock, MonotonicClock
from vinenav.runtime.inbox import Inbox

log = logging.getLogger("vinenav.bus")

M = TypeVar("M", bound=Message)

#: (key, payload, received_ns) as it travels through an inbox
RawItem = tuple[str, bytes, int]
#: put(pieces, total bytes) -> False when the transport wants the joined payload instead
PutParts = Callable[[list, int], bool]


@dataclass(frozen=True)
class Sample(Generic[M]):
    key: str
    msg: M
    received_ns: int


class _RateLimitedLog:
    """At most one line per key and kind of problem every ``period_s`` seconds, with the count
    of the rest (a broken producer at 15 Hz must not flood the log)."""

    def __init__(self, period_s: float = 5.0):
        self.period_s = period_s
        self._last: dict[str, tuple[float, int]] = {}

    def warning(self, key: str, text: str) -> None:
        now = time.monotonic()
        last, suppressed = self._last.get(key, (-1e9, 0))
        if now - last >= self.period_s:
            more = f" ({suppressed} more since last report)" if suppressed else ""
            log.warning("%s%s", text, more)
            self._last[key] = (now, 0)
        else:
            self._last[key] = (last, suppressed + 1)


class SequenceGaps:
    """Sequence numbers (``seq``, per key) that never arrived: ``lost``. A publisher that starts
    again from 1 is a new sequence, not a gap."""

    def __init__(self) -> None:
        self.lost = 0
        self._last: dict[str, int] = {}

    def see(self, key: str, seq: int) -> None:
        last = self._last.get(key)
        if last is not None and seq > last + 1:
            self.lost += seq - last - 1
        self._last[key] = seq


class Subscription(Generic[M]):
    """Decoded samples of one topic (one key, or every key of a parametrized topic).

    Payloads are decoded where they arrive (on Zenoh's thread, before the loop is woken), so the
    asyncio side only takes ready messages and a malformed payload never reaches it: it is
    counted in ``errors``, logged (rate-limited) and dropped. ``gaps`` counts the sequence numbers
    (``seq``, per key) that never arrived: samples lost on the way, before any queue of this
    subscription (a publisher that starts again from 1 is a new sequence, not a gap)."""

    def __init__(self, topic: Topic, keyexpr: str, inbox: Inbox[Sample[M]], clock: Clock, undeclare: Callable[[], None]):
        self.topic = topic
        self.keyexpr = keyexpr
        self._inbox = inbox
        self._clock = clock
        self._undeclare = undeclare
        self.latest: M | None = None
        self.latest_received_ns: int | None = None
        self.errors = 0
        self._seq = SequenceGaps()
        self._bad_input = _RateLimitedLog()

    def push(self, item: RawItem) -> None:
        """Decode one received payload into the inbox (any thread)."""
        key, payload, received_ns = item
        try:
            msg = decode_as(self.topic.model, payload, key)
        except DecodeError as e:
            self.errors += 1
            self._bad_input.warning(f"{key}:{e.problem.split(':')[0]}", f"dropped malformed message on {e}")
            return
        self._seq.see(key, msg.seq)
        self._inbox.push(Sample(key, msg, received_ns))  # type: ignore[arg-type]

    @property
    def gaps(self) -> int:
        return self._seq.lost

    def _take(self, s: Sample[M]) -> Sample[M]:
        self.latest, self.latest_received_ns = s.msg, s.received_ns
        return s

    async def recv_sample(self) -> Sample[M]:
        return self._take(await self._inbox.get())

    async def recv(self) -> M:
        return (await self.recv_sample()).msg

    def poll(self) -> M | None:
        """Every pending sample decoded in order (non-blocking); returns the newest, or None."""
        newest = None
        while (s := self._inbox.get_nowait()) is not None:
            newest = self._take(s).msg
        return newest

    def drain(self) -> list[M]:
        """Every pending sample decoded, in order (non-blocking): for topics where each message
        counts, not only the newest (a stop and a release from two sources)."""
        out = []
        while (s := self._inbox.get_nowait()) is not None:
            out.append(self._take(s).msg)
        return out

    async def recv_covering(self, stamp_ns: int, timeout_s: float = 1.0) -> M | None:
        """The newest sample stamped ``stamp_ns`` or later: from what is pending, else the next
        ones to arrive. In lockstep a clock tick says which samples exist before it
        (``SimClock.inputs_ns``); samples of different keys may still be on their way. None if it
        does not come within ``timeout_s`` (wall time)."""
        self.poll()
        if self.latest is not None and self.latest.stamp_ns >= stamp_ns:
            return self.latest
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while (left := deadline - loop.time()) > 0:
            try:
                msg = await asyncio.wait_for(self.recv(), left)
            except TimeoutError:
                break
            if msg.stamp_ns >= stamp_ns:
                return self.poll() or msg
        return None

    def age_s(self) -> float:
        if self.latest_received_ns is None:
            return float("inf")
        return (self._clock.now_ns() - self.latest_received_ns) / 1e9

    def fresh(self, max_age_s: float | None = None) -> bool:
        """A sample arrived within ``max_age_s`` (default: three nominal periods of the topic)."""
        return self.age_s() <= (self.topic.max_age_s if max_age_s is None else max_age_s)

    @property
    def dropped(self) -> int:
        return self._inbox.dropped

    @property
    def received(self) -> int:
        """Payloads that arrived, malformed ones included."""
        return self._inbox.received + self.errors

    def close(self) -> None:
        self._undeclare()


class RawSubscription:
    """Undecoded payloads of any key expression (recorder, bridges)."""

    def __init__(self, keyexpr: str, inbox: Inbox[RawItem], undeclare: Callable[[], None]):
        self.keyexpr = keyexpr
        self._inbox = inbox
        self._undeclare = undeclare

    async def recv(self) -> RawItem:
        return await self._inbox.get()

    def poll(self) -> RawItem | None:
        return self._inbox.get_nowait()

    @property
    def dropped(self) -> int:
        return self._inbox.dropped

    def close(self) -> None:
        self._undeclare()


class Publisher(Generic[M]):
    """Publishes one concrete key. Fills ``seq``, and ``stamp_ns`` from the clock unless the
    message was given one explicitly (0 included: simulation time starts at 0)."""

    def __init__(self, topic: Topic, key: str, put: Callable[[bytes], None], matching: Callable[[], bool],
                 clock: Clock, undeclare: Callable[[], None], put_parts: PutParts | None = None):
        self.topic = topic
        self.key = key
        self._put = put
        self._put_parts = put_parts
        self._matching = matching
        self._clock = clock
        self._undeclare = undeclare
        self._seq = 0
        self._encoder = FrameEncoder()

    def publish(self, msg: M) -> M:
        if not isinstance(msg, self.topic.model):
            raise TypeError(f"{self.key} carries {self.topic.model.__name__}, not {type(msg).__name__}")
        self._seq += 1
        msg.seq = self._seq
        if "stamp_ns" not in msg.model_fields_set:
            msg.stamp_ns = self._clock.now_ns()
        parts, total = self._encoder.parts(msg)
        if self._put_parts is None or not self._put_parts(parts, total):
            self._put(self._encoder.join(parts, total))
        return msg

    @property
    def matching(self) -> bool:
        """Whether anyone subscribes to this key right now."""
        return self._matching()

    def close(self) -> None:
        self._undeclare()


def _key_for(topic: Topic, params: dict[str, str]) -> str:
    if set(params) == set(topic.params):
        return topic.key(**params)
    if params:  # bind some parameters, leave the rest as wildcards
        pattern = topic.pattern
        for k in topic.params:
            pattern = pattern.replace("{" + k + "}", params.get(k, "*"))
        return pattern
    return topic.keyexpr


class ServiceWatch:
    """The live services (``health/<service>`` tokens); ``lost(name)`` is True once a service
    that was seen alive has gone, until it is back."""

    def __init__(self, clock: Clock):
        self.clock = clock
        self.alive: set[str] = set()
        self.lost_at: dict[str, int] = {}
        self._lock = threading.Lock()

    def _update(self, service: str, alive: bool) -> None:
        with self._lock:
            if alive:
                self.alive.add(service)
                self.lost_at.pop(service, None)
            elif service in self.alive:
                self.alive.discard(service)
                self.lost_at[service] = self.clock.now_ns()

    def lost(self, service: str) -> bool:
        return service in self.lost_at


class UndeclaredTopic(RuntimeError):
    """A process asked for a publisher or a subscription its node does not declare."""


@dataclass(frozen=True)
class Contract:
    """What a process declares it takes (``INPUTS``) and gives (``OUTPUTS``), its
    ``services/<name>/node.py``. A bus under a contract hands out only those: any other typed
    publisher or subscription raises :class:`UndeclaredTopic` (a process creates its publishers
    and subscriptions as it starts, so it fails at start, naming the topic). The simulator's
    ``clock`` is the runtime's own (a service on ``VINENAV_CLOCK=sim`` follows it) and is always
    allowed; raw key expressions (the recorder's and the replay's) are not topics and not held."""

    service: str
    inputs: frozenset[str]
    outputs: frozenset[str]

    @classmethod
    def of(cls, service: str, inputs, outputs) -> Contract:
        return cls(service, frozenset(t.keyexpr for t in inputs), frozenset(t.keyexpr for t in outputs))

    def check(self, topic: Topic, as_input: bool) -> None:
        declared, what, where = (self.inputs, "subscribes to", "INPUTS") if as_input else \
            (self.outputs, "publishes", "OUTPUTS")
        if topic.keyexpr not in declared and not (as_input and topic is CLOCK):
            raise UndeclaredTopic(f"{self.service} {what} {topic.keyexpr}, which its {where} do not declare "
                                  f"(services/{self.service}/node.py: {', '.join(sorted(declared)) or 'none'})")


class Bus(ABC):
    """Typed pub/sub plus liveliness; subclasses provide the transport."""

    def __init__(self, clock: Clock | None = None):
        self.clock: Clock = clock or MonotonicClock()
        self._closers: list[Callable[[], None]] = []
        self._closed = False
        self.contract: Contract | None = None  # set by the runtime for a process (run_service's node)

    # ------------------------------------------------------------ transport hooks
    @abstractmethod
    def _declare_publisher(self, key: str, topic: Topic | None) -> tuple[Callable[[bytes], None], Callable[[], bool], Callable[[], None]]:
        """-> (put(payload), matching(), undeclare())"""

    def _parts_sender(self, put: Callable[[bytes], None]) -> PutParts | None:
        """A transport that writes an encoded message's pieces into its own buffer itself."""
        return None

    @abstractmethod
    def _declare_subscriber(self, keyexpr: str, push: Callable[[RawItem], None]) -> Callable[[], None]:
        """Deliver every sample on ``keyexpr`` to ``push`` (from any thread); -> undeclare()"""

    @abstractmethod
    def declare_token(self, service: str) -> None:
        """Liveliness token ``health/<service>``, alive as long as this bus is open."""

    @abstractmethod
    async def live_services(self, timeout_s: float = 1.0) -> list[str]:
        """Names of the services whose liveliness token is alive."""

    @abstractmethod
    def _watch_tokens(self, on_change: Callable[[str, bool], None]) -> Callable[[], None]:
        """Call ``on_change(service, alive)`` for every token there is and as tokens come and go
        (from any thread); -> undeclare()"""

    def watch_services(self) -> ServiceWatch:
        """Which services are alive, kept up to date from their liveliness tokens: a service
        that is killed loses its token as soon as its session's link drops."""
        w = ServiceWatch(self.clock)
        self._closers.append(self._watch_tokens(w._update))
        return w

    @abstractmethod
    def _close_transport(self) -> None: ...

    # ------------------------------------------------------------ typed API
    def publisher(self, topic: Topic, **params: str) -> Publisher:
        if self.contract is not None:
            self.contract.check(topic, as_input=False)
        key = topic.key(**params)
        put, matching, undeclare = self._declare_publisher(key, topic)
        self._closers.append(undeclare)
        return Publisher(topic, key, put, matching, self.clock, undeclare, self._parts_sender(put))

    def subscribe(self, topic: Topic, depth: int | None = None, **params: str) -> Subscription:
        if self.contract is not None:
            self.contract.check(topic, as_input=True)
        keyexpr = _key_for(topic, params)
        if depth is None:
            # keep-newest means one slot per key: a wildcard over N cameras keeps N
            depth = topic.depth * (1 if "*" not in keyexpr else len(topic.keys()))
        sub: Subscription = Subscription(topic, keyexpr, Inbox(asyncio.get_running_loop(), depth), self.clock,
                                         undeclare=lambda: None)
        sub._undeclare = self._declare_subscriber(keyexpr, sub.push)  # sub.push decodes into its inbox
        self._closers.append(sub._undeclare)
        return sub

    def subscribe_raw(self, keyexprs: list[str], depth: int = 64) -> RawSubscription:
        """One inbox fed by every key expression in ``keyexprs`` (FIFO, drop-oldest)."""
        inbox: Inbox[RawItem] = Inbox(asyncio.get_running_loop(), depth)
        undeclares = [self._declare_subscriber(k, inbox.push) for k in keyexprs]

        def undeclare() -> None:
            for u in undeclares:
                u()

        self._closers.append(undeclare)
        return RawSubscription(",".join(keyexprs), inbox, undeclare)

    def raw_publisher(self, key: str, block: bool = False) -> tuple[Callable[[bytes], None], Callable[[], bool]]:
        """(put(payload), matching()) for already encoded messages (replay). QoS comes from the
        registry when the key is known; ``block`` makes a full transmit queue wait instead of drop."""
        try:
            topic = lookup(key)
        except KeyError:
            topic = None
        if block and topic is not None:
            topic = dataclasses.replace(topic, congestion=Congestion.BLOCK)
        put, matching, undeclare = self._declare_publisher(key, topic)
        self._closers.append(undeclare)
        return put, matching

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for undeclare in reversed(self._closers):
            try:
                undeclare()
            except Exception as e:  # already gone; closing must finish
                log.debug("undeclare failed: %s", e)
        self._closers.clear()
        self._close_transport()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ---------------------------------------------------------------- Zenoh

_CONGESTION = {Congestion.DROP: zenoh.CongestionControl.DROP, Congestion.BLOCK: zenoh.CongestionControl.BLOCK}
_PRIORITY = {p: getattr(zenoh.Priority, p.name) for p in Priority}
_RELIABILITY = {Reliability.RELIABLE: zenoh.Reliability.RELIABLE, Reliability.BEST_EFFORT: zenoh.Reliability.BEST_EFFORT}
_ENCODING = zenoh.Encoding("application/" + WIRE_ENCODING)
#: messages at least this large are written into shared memory by the publisher itself
_SHM_MIN = 64 * 1024


def _once(fn: Callable[[], None]) -> Callable[[], None]:
    done = False

    def run() -> None:
        nonlocal done
        if not done:
            done = True
            fn()

    return run


class ZenohBus(Bus):
    def __init__(self, session: zenoh.Session, clock: Clock | None = None):
        super().__init__(clock)
        tune_allocator()
        self._shm = shm.frames()  # a bad VINENAV_SHM_MB fails here, when the service starts
        self.session = session
        self._tokens: list[zenoh.LivelinessToken] = []

    def _declare_publisher(self, key, topic):
        kw = {}
        if topic is not None:
            kw = dict(
                congestion_control=_CONGESTION[topic.congestion],
                priority=_PRIORITY[topic.priority],
                express=topic.express,
                reliability=_RELIABILITY[topic.reliability],
            )
        pub = self.session.declare_publisher(key, encoding=_ENCODING, **kw)
        return pub.put, lambda: pub.matching_status.matching, _once(pub.undeclare)

    def _parts_sender(self, put):
        pool = self._shm

        def put_parts(parts: list, total: int) -> bool:
            if total < _SHM_MIN:
                return False
            payload = pool.payload(parts, total)
            if payload is None:
                return False
            put(payload)
            return True

        return put_parts

    def _declare_subscriber(self, keyexpr, push):
        now = self.clock.now_ns

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                push((str(sample.key_expr), sample.payload.to_bytes(), now()))
            except Exception as e:  # never let an exception reach Zenoh's thread
                log.error("subscriber callback for %s failed: %s", keyexpr, e)

        sub = self.session.declare_subscriber(keyexpr, on_sample)
        return _once(sub.undeclare)

    def declare_token(self, service: str) -> None:
        self._tokens.append(self.session.liveliness().declare_token(health_key(service)))

    async def live_services(self, timeout_s: float = 1.0) -> list[str]:
        def query() -> list[str]:
            names = []
            for reply in self.session.liveliness().get(HEALTH_KEYEXPR, timeout=timeout_s):
                if reply.ok is not None:
                    names.append(str(reply.ok.key_expr).split("/", 1)[1])
            return sorted(set(names))

        return await asyncio.to_thread(query)

    def _watch_tokens(self, on_change):
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                name = str(sample.key_expr).split("/", 1)[1]
                on_change(name, sample.kind == zenoh.SampleKind.PUT)
            except Exception as e:  # never let an exception reach Zenoh's thread
                log.error("liveliness callback failed: %s", e)

        sub = self.session.liveliness().declare_subscriber(HEALTH_KEYEXPR, on_sample, history=True)
        return _once(sub.undeclare)

    def _close_transport(self) -> None:
        for t in self._tokens:
            try:
                t.undeclare()
            except Exception:
                pass
        self._tokens.clear()
        self.session.close()


# ---------------------------------------------------------------- in memory


class _MemoryNet:
    def __init__(self) -> None:
        self.subs: dict[int, tuple[zenoh.KeyExpr, Callable[[RawItem], None], Clock]] = {}
        self.next = 0
        self.tokens: set[str] = set()
        self.watchers: dict[int, Callable[[str, bool], None]] = {}
        self.sent: list[tuple[str, bytes]] = []
        self.keep_sent = True


class MemoryBus(Bus):
    """One process, no network: same codec, QoS-free delivery, same inboxes and drop rules.

    ``sent`` keeps every message published through it (decoded), for assertions in tests.
    ``peer(clock)`` is another endpoint of the same in-memory network with its own clock, so
    several services (e.g. a simulator on its own time and a controller on the sim clock) run
    together in one test.
    """

    def __init__(self, clock: Clock | None = None, _net: _MemoryNet | None = None, keep_sent: bool = True):
        super().__init__(clock)
        self._net = _net or _MemoryNet()
        self._net.keep_sent = self._net.keep_sent and keep_sent
        self._mine: set[int] = set()
        self._my_tokens: set[str] = set()

    def peer(self, clock: Clock | None = None) -> MemoryBus:
        return MemoryBus(clock, self._net)

    @property
    def sent(self) -> list[tuple[str, bytes]]:
        return self._net.sent

    def _deliver(self, key: str, payload: bytes | bytearray) -> None:
        payload = bytes(payload)  # publishers reuse their buffer; Zenoh copies it, so do we
        if self._net.keep_sent:
            self._net.sent.append((key, payload))
        ke = zenoh.KeyExpr(key)
        for expr, push, clock in list(self._net.subs.values()):
            if expr.intersects(ke):
                push((key, payload, clock.now_ns()))

    def _declare_publisher(self, key, topic):
        ke = zenoh.KeyExpr(key)
        return (lambda payload: self._deliver(key, payload),
                lambda: any(e.intersects(ke) for e, _, _ in self._net.subs.values()),
                lambda: None)

    def _declare_subscriber(self, keyexpr, push):
        sid = self._net.next
        self._net.next += 1
        self._net.subs[sid] = (zenoh.KeyExpr(keyexpr), push, self.clock)
        self._mine.add(sid)
        return lambda: self._net.subs.pop(sid, None) and None

    def inject(self, key: str, payload: bytes) -> None:
        """Deliver raw bytes as if a remote peer had published them (malformed-input tests)."""
        self._deliver(key, payload)

    def messages(self, topic: Topic, **params: str) -> list[Message]:
        """Every message published on ``topic`` (matching ``params``), decoded, in order."""
        expr = zenoh.KeyExpr(_key_for(topic, params))
        return [decode_as(topic.model, p, k) for k, p in self._net.sent if expr.intersects(zenoh.KeyExpr(k))]

    def declare_token(self, service: str) -> None:
        name = health_key(service).split("/", 1)[1]
        self._net.tokens.add(name)
        self._my_tokens.add(name)
        for w in list(self._net.watchers.values()):
            w(name, True)

    async def live_services(self, timeout_s: float = 1.0) -> list[str]:
        return sorted(self._net.tokens)

    def _watch_tokens(self, on_change):
        wid = self._net.next
        self._net.next += 1
        self._net.watchers[wid] = on_change
        for name in sorted(self._net.tokens):
            on_change(name, True)
        return lambda: self._net.watchers.pop(wid, None) and None

    def _close_transport(self) -> None:
        for name in self._my_tokens:
            self._net.tokens.discard(name)
            for w in list(self._net.watchers.values()):
                w(name, False)
        self._my_tokens.clear()
        for sid in self._mine:
            self._net.subs.pop(sid, None)
        self._mine.clear()
