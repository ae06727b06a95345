"""Publish poses to a live posegauge evaluator (``posegauge listen``) from Python.

This module speaks posegauge's wire contract (``shared/src/wire.rs``) over iceoryx2 shared
memory with the official iceoryx2 Python binding (``pip install 'iceoryx2==0.10.*'``); it has no
other dependency. It mirrors the C API (``publisher/include/posegauge.h``): one
:class:`Producer` is one stream (``"estimate"`` or ``"reference"``) of one topic, with sequence
numbers, event notification and an explicit end of stream handled inside::

    from posegauge_producer import Producer

    with Producer("robot1", stream="estimate", lossless=True) as p:
        for stamp_ns, xyz, qxyzw in poses:
            p.send(stamp_ns, xyz, qxyzw)
    # leaving the block sent end of stream and waited for the evaluator to take it

Services of a topic ``T`` (each with the attribute ``posegauge.wire_version = "2"``):

* ``posegauge/T/estimate``, ``posegauge/T/reference``: publish-subscribe of :class:`PoseSample`
  plus an event service of the same name (event id :data:`EVENT_DATA` after every sample);
* ``posegauge/T/metrics``: publish-subscribe of :class:`MetricsSnapshot` (the evaluator's live
  results), read here to learn when the evaluator has consumed end of stream;
* ``posegauge/T/health``: publish-subscribe of :class:`HealthEvent`, one per state change of a
  health rule (the producer does not open it; :class:`Monitor` reads it and the metrics).

Every service is opened with exactly the QoS of ``wire.rs`` ``open_channel``: iceoryx2 fixes the
QoS at creation and refuses an opener that asks for more, so both sides must ask for the same.

Nothing invalid reaches the wire: :meth:`Producer.send` checks every number and raises
:class:`ValueError` before anything is published. Transport problems raise :class:`ProducerError`
(or one of its subclasses :class:`NoEvaluator`, :class:`EvaluatorGone`, :class:`Incompatible`).

Signals: no signal handler is installed (the node is created with
``SignalHandlingMode.Disabled`` and every wait is a plain ``time.sleep``), so ``KeyboardInterrupt``
works as usual; leaving a ``with`` block on an exception marks the end of stream as interrupted.

Threads: the binding's ``ServiceType.Ipc`` ports are iceoryx2's thread-safe variant; a producer
serialises its own operations with a lock, so it may be used (and garbage-collected) from any
thread, though not usefully from two at once.
"""

from __future__ import annotations

import ctypes
import math
import re
import threading
import time
import weakref
from numbers import Integral, Real
from types import TracebackType
from typing import Iterable, Optional, Type

import iceoryx2 as iox2

__all__ = [
    "WIRE_VERSION",
    "POSE_MAGIC",
    "METRICS_MAGIC",
    "HEALTH_MAGIC",
    "VERSION_ATTRIBUTE",
    "POSE_BUFFER",
    "METRICS_BUFFER",
    "HEALTH_BUFFER",
    "MAX_PUBLISHERS",
    "MAX_SUBSCRIBERS",
    "MAX_NODES",
    "MAX_TOPIC_LEN",
    "MAX_POSITION_M",
    "MAX_STAMP_NS",
    "QUATERNION_NORM_MIN",
    "FLAG_END_OF_STREAM",
    "FLAG_RESET",
    "FLAG_HAS_CONFIDENCE",
    "FLAG_MONOTONIC_STAMP",
    "FLAG_INTERRUPTED",
    "FLAGS_KNOWN",
    "METRICS_FINAL",
    "METRICS_REFERENCE_ENDED",
    "METRICS_ESTIMATE_ENDED",
    "EVENT_DATA",
    "EVENT_NOTIFIER_DROPPED",
    "EVENT_NOTIFIER_DEAD",
    "HEALTH_OK",
    "HEALTH_WARN",
    "HEALTH_ERROR",
    "HEALTH_LEVELS",
    "HEALTH_RULES",
    "PoseSample",
    "MetricsSnapshot",
    "HealthEvent",
    "ProducerError",
    "NoEvaluator",
    "EvaluatorGone",
    "Incompatible",
    "Producer",
    "Monitor",
    "validate_topic",
    "service_name",
    "open_channel",
    "create_node",
    "monotonic_ns",
]

# ---------------------------------------------------------------------------------------------
# Constants: the same values as shared/src/wire.rs (and evaluator/src/validate.rs).

#: Version of the wire types; bumped whenever a field, its meaning or the layout changes.
WIRE_VERSION: int = 2
#: ``"PGPS"``: marks a :class:`PoseSample`.
POSE_MAGIC: int = 0x5350_4750
#: ``"PGMS"``: marks a :class:`MetricsSnapshot`.
METRICS_MAGIC: int = 0x534D_4750
#: ``"PGHE"``: marks a :class:`HealthEvent`.
HEALTH_MAGIC: int = 0x4548_4750
#: Attribute key carrying the wire version on every service.
VERSION_ATTRIBUTE: str = "posegauge.wire_version"

#: Subscriber buffer of the pose services, samples.
POSE_BUFFER: int = 1024
#: Subscriber buffer of the metrics service.
METRICS_BUFFER: int = 8
#: Subscriber buffer of the health service: state changes a slow monitor can fall behind by
#: before the oldest are overwritten (it sees the gap in ``HealthEvent.sequence``).
HEALTH_BUFFER: int = 64
#: Publishers per service.
MAX_PUBLISHERS: int = 4
#: Subscribers per service.
MAX_SUBSCRIBERS: int = 8
#: Nodes per service.
MAX_NODES: int = 16
#: Notifiers per event service (``MAX_PUBLISHERS + 2`` in wire.rs).
MAX_NOTIFIERS: int = MAX_PUBLISHERS + 2
#: Listeners per event service.
MAX_LISTENERS: int = MAX_SUBSCRIBERS
#: Longest topic name: ``posegauge/T/reference`` stays within iceoryx2's 255 bytes.
MAX_TOPIC_LEN: int = 255 - len("posegauge//reference")

#: Largest accepted |position component|, metres (the evaluator rejects larger ones).
MAX_POSITION_M: float = 1e8
#: Largest accepted |stamp|, nanoseconds.
MAX_STAMP_NS: int = 1 << 62
#: Smallest accepted quaternion norm (the evaluator rejects smaller ones as zero).
QUATERNION_NORM_MIN: float = 1e-6

# Bits of PoseSample.flags.
#: Last sample of the stream: no pose in it, only the final sequence number.
FLAG_END_OF_STREAM: int = 1 << 0
#: The producer restarted or its clock jumped: a new segment starts at this sample.
FLAG_RESET: int = 1 << 1
#: ``confidence`` holds a value.
FLAG_HAS_CONFIDENCE: int = 1 << 2
#: ``stamp_ns`` is on this host's ``CLOCK_MONOTONIC``, comparable with ``publish_ns``.
FLAG_MONOTONIC_STAMP: int = 1 << 3
#: With ``FLAG_END_OF_STREAM``: the producer stopped early, the stream is cut.
FLAG_INTERRUPTED: int = 1 << 4
#: Every bit defined in this wire version.
FLAGS_KNOWN: int = (
    FLAG_END_OF_STREAM | FLAG_RESET | FLAG_HAS_CONFIDENCE | FLAG_MONOTONIC_STAMP | FLAG_INTERRUPTED
)

# Bits of MetricsSnapshot.flags.
#: The evaluator's final snapshot: it has every end of stream and wrote its report.
METRICS_FINAL: int = 1 << 0
#: The reference stream ended.
METRICS_REFERENCE_ENDED: int = 1 << 1
#: The estimate stream ended.
METRICS_ESTIMATE_ENDED: int = 1 << 2

# Event ids on the event services.
#: New samples are waiting.
EVENT_DATA: int = 1
#: A notifier of the service was dropped (the producer left).
EVENT_NOTIFIER_DROPPED: int = 2
#: A notifier's process died.
EVENT_NOTIFIER_DEAD: int = 3

# Levels of a health rule (HealthEvent.level, MetricsSnapshot.health_level).
#: Within bounds.
HEALTH_OK: int = 0
#: Beyond the warning threshold for the hold time.
HEALTH_WARN: int = 1
#: Beyond the error threshold for the hold time.
HEALTH_ERROR: int = 2
#: Level names by value, as wire.rs ``health_levels::name``.
HEALTH_LEVELS: tuple = ("ok", "warn", "error")

#: Health rule names by id (``HealthEvent.rule``, bit of ``MetricsSnapshot.health_active``), as
#: wire.rs ``health_rules::NAMES``; WIRE.md's Health rules table gives each one's value and unit.
HEALTH_RULES: tuple = (
    "estimate_dropout",
    "estimate_rate",
    "stamp_backwards",
    "stamp_future",
    "position_jump",
    "attitude_jump",
    "speed",
    "angular_rate",
    "acceleration",
    "latency",
    "confidence",
    "drift_translation",
    "drift_rotation",
    "velocity_error",
)

_STREAMS = ("estimate", "reference")
_ENDED_FLAG = {"estimate": METRICS_ESTIMATE_ENDED, "reference": METRICS_REFERENCE_ENDED}

#: End of stream: how long it is resent until every subscriber has it, then how long the
#: producer waits for the evaluator to confirm (as the C API's ``pg_producer_close``).
END_OF_STREAM_TIMEOUT_S: float = 5.0
CONFIRM_TIMEOUT_S: float = 5.0

# ---------------------------------------------------------------------------------------------
# Wire types.


class PoseSample(ctypes.Structure):
    """One pose of one stream: the Rust ``#[repr(C)] PoseSample`` (104 bytes, alignment 8).

    Fields: ``magic`` (:data:`POSE_MAGIC`), ``version`` (:data:`WIRE_VERSION`), ``flags``
    (``FLAG_*``), ``reserved`` (0), ``sequence`` (per stream, from 0 without gaps), ``stamp_ns``
    (sensor clock), ``publish_ns`` (``CLOCK_MONOTONIC`` at send), ``position`` (metres),
    ``orientation_xyzw`` (quaternion, scalar last), ``confidence`` (NaN unless
    :data:`FLAG_HAS_CONFIDENCE`).
    """

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("version", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_int64),
        ("publish_ns", ctypes.c_int64),
        ("position", ctypes.c_double * 3),
        ("orientation_xyzw", ctypes.c_double * 4),
        ("confidence", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name, as ``#[type_name("posegauge::PoseSample")]`` in wire.rs.

        The binding's ``get_type_name`` uses this static method when the class has one;
        otherwise the type name would be the Python class name and the Rust evaluator would
        refuse the service with ``IncompatibleTypes``.
        """
        return "posegauge::PoseSample"


class MetricsSnapshot(ctypes.Structure):
    """The evaluator's live results: the Rust ``#[repr(C)] MetricsSnapshot`` (256 bytes).

    Unknown values are NaN (floats), zero (counts) or -1 (latencies). ``flags`` holds
    ``METRICS_*`` bits. The ``win_*`` values cover the last ``window_ns`` of stream time
    (``listen --window S``, 10 s by default); ``health_level`` is the highest ``HEALTH_*`` level of
    the rules now active, and bit ``r`` of ``health_active`` is set while rule ``HEALTH_RULES[r]``
    is active.
    """

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("version", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("estimate_received", ctypes.c_uint64),
        ("reference_received", ctypes.c_uint64),
        ("estimate_lost", ctypes.c_uint64),
        ("reference_lost", ctypes.c_uint64),
        ("rejected", ctypes.c_uint64),
        ("matched", ctypes.c_uint64),
        ("reference_knots", ctypes.c_uint64),
        ("matched_knots", ctypes.c_uint64),
        ("last_estimate_stamp_ns", ctypes.c_int64),
        ("ate_rmse_m", ctypes.c_double),
        ("rpe_translation_rmse_m", ctypes.c_double),
        ("rpe_rotation_rmse_deg", ctypes.c_double),
        ("r_p", ctypes.c_double),
        ("r_r", ctypes.c_double),
        ("latency_p50_ns", ctypes.c_int64),
        ("latency_p99_ns", ctypes.c_int64),
        ("window_ns", ctypes.c_int64),
        ("win_drift_translation_m_per_s", ctypes.c_double),
        ("win_drift_rotation_deg_per_s", ctypes.c_double),
        ("win_velocity_error_median_m_per_s", ctypes.c_double),
        ("win_angular_velocity_error_median_deg_per_s", ctypes.c_double),
        ("win_r_p", ctypes.c_double),
        ("win_r_r", ctypes.c_double),
        ("win_estimate_rate_hz", ctypes.c_double),
        ("win_longest_estimate_gap_s", ctypes.c_double),
        ("win_latency_p99_ns", ctypes.c_int64),
        ("confidence_last", ctypes.c_double),
        ("win_confidence_min", ctypes.c_double),
        ("health_level", ctypes.c_uint32),
        ("health_active", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name, as ``#[type_name("posegauge::MetricsSnapshot")]``."""
        return "posegauge::MetricsSnapshot"


class HealthEvent(ctypes.Structure):
    """One change of a health rule's level: the Rust ``#[repr(C)] HealthEvent`` (64 bytes).

    Fields: ``magic`` (:data:`HEALTH_MAGIC`), ``version``, ``rule`` (index into
    :data:`HEALTH_RULES`), ``level`` and ``previous_level`` (``HEALTH_*``), ``reserved``,
    ``sequence`` (per evaluator, from 0: a gap means events were overwritten), ``stamp_ns`` (stream
    time of the decision), ``raised_ns`` (stream time the rule left OK), ``value`` and
    ``threshold`` (in the rule's unit, WIRE.md).
    """

    _fields_ = [
        ("magic", ctypes.c_uint32),
        ("version", ctypes.c_uint32),
        ("rule", ctypes.c_uint32),
        ("level", ctypes.c_uint32),
        ("previous_level", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("sequence", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_int64),
        ("raised_ns", ctypes.c_int64),
        ("value", ctypes.c_double),
        ("threshold", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name, as ``#[type_name("posegauge::HealthEvent")]``."""
        return "posegauge::HealthEvent"


# The layout is the contract: fail at import rather than on the wire.
assert ctypes.sizeof(PoseSample) == 104 and ctypes.alignment(PoseSample) == 8
assert ctypes.sizeof(MetricsSnapshot) == 256 and ctypes.alignment(MetricsSnapshot) == 8
assert ctypes.sizeof(HealthEvent) == 64 and ctypes.alignment(HealthEvent) == 8

# ---------------------------------------------------------------------------------------------
# Errors.


class ProducerError(Exception):
    """A transport failure; ``service`` names the iceoryx2 service concerned (or ``None``)."""

    def __init__(self, message: str, service: Optional[str] = None) -> None:
        super().__init__(message)
        self.service = service


class NoEvaluator(ProducerError):
    """Lossless: no evaluator subscribed within the connect timeout."""


class EvaluatorGone(ProducerError):
    """Lossless: the evaluator went away (its process died or it left)."""


class Incompatible(ProducerError):
    """The service exists with another wire version, payload layout or QoS."""


# ---------------------------------------------------------------------------------------------
# Helpers shared with replay_tum.py.


def monotonic_ns() -> int:
    """``CLOCK_MONOTONIC`` in nanoseconds (the clock of ``publish_ns`` and monotonic stamps)."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def validate_topic(topic: str) -> None:
    """Checks a topic name as wire.rs ``validate_topic``: 1 to :data:`MAX_TOPIC_LEN` ASCII
    letters, digits, ``_``, ``-`` or ``.``; raises :class:`ValueError` otherwise."""
    if not isinstance(topic, str):
        raise ValueError(f"invalid topic {topic!r}: expected a string")
    if not topic:
        raise ValueError(f"invalid topic {topic!r}: it is empty")
    if len(topic.encode("utf-8")) > MAX_TOPIC_LEN:
        raise ValueError(f"invalid topic {topic!r}: it is longer than {MAX_TOPIC_LEN} bytes")
    if not all(c.isascii() and (c.isalnum() or c in "_-.") for c in topic):
        raise ValueError(f"invalid topic {topic!r}: use only ASCII letters, digits, '_', '-' and '.'")


def service_name(topic: str, leaf: str) -> str:
    """``posegauge/<topic>/<leaf>``."""
    return f"posegauge/{topic}/{leaf}"


_log_level_set = False


def create_node(name: str) -> "iox2.Node":
    """Creates an iceoryx2 node named ``name`` with the default config.

    iceoryx2's logging is quietened to errors unless ``IOX2_LOG_LEVEL`` says otherwise (once per
    process: the log level is global). Signal handling is disabled: with the binding's default
    (``HandleTerminationRequests``) iceoryx2 takes over SIGINT/SIGTERM and Python would no longer
    raise ``KeyboardInterrupt``.
    """
    global _log_level_set
    if not _log_level_set:
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        _log_level_set = True
    try:
        return (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
    except Exception as e:  # the binding raises its own exception classes
        raise ProducerError(f"cannot create the iceoryx2 node {name!r}: {_detail(e)}") from e


def _detail(e: BaseException) -> str:
    """iceoryx2's error text (the binding puts the Rust variant in the message)."""
    return str(e.args[0]) if e.args else type(e).__name__


# iceoryx2 open errors that mean "the existing service is defined differently".
_INCOMPATIBLE_MARKERS = ("Incompatible", "DoesNotSupport")


def _peer_description(name: str) -> tuple[str, str, str]:
    """(version attribute, payload size, payload type name) of the existing publish-subscribe
    service ``name``, each ``"unknown"``/``"?"`` when not readable.

    The binding's ``ServiceDetails`` exposes the attributes but not the static config, so the
    payload size and type name are read from its ``str()`` (Rust's pretty ``Debug``; best effort).
    """
    version, size, type_name = "unknown", "?", "?"
    try:
        details = iox2.Service.details(
            iox2.ServiceName.new(name),
            iox2.config.global_config(),
            iox2.MessagingPattern.PublishSubscribe,
            iox2.ServiceType.Ipc,
        )
        if details is None:
            return version, size, type_name
        values = details.attributes().key_values(iox2.AttributeKey.new(VERSION_ATTRIBUTE))
        if values:
            version = values[0].to_string()
        m = re.search(
            r'payload: TypeDetail \{\s*variant: \w+,\s*type_name: StaticString<\d+> '
            r'\{ len: \d+, data: "(.*?)" \},\s*size: (\d+)',
            str(details),
        )
        if m:
            type_name, size = m.group(1), m.group(2)
    except Exception:
        pass
    return version, size, type_name


def _incompatible(name: str, topic: str, payload_type: type, e: BaseException, what: str) -> Incompatible:
    """The :class:`Incompatible` error for a failed open of ``name``, saying what differs."""
    detail = _detail(e)
    doctor = f"`posegauge doctor --topic {topic}` shows what differs"
    ours_size, ours_type = ctypes.sizeof(payload_type), payload_type.type_name()
    if what == "publish-subscribe" and ("IncompatibleTypes" in detail or "IncompatibleAttributes" in detail):
        peer, peer_size, peer_type = _peer_description(name)
        if peer != str(WIRE_VERSION):
            why = (
                f"it speaks posegauge wire version {peer} ({peer_size} B samples of {peer_type}); this "
                f"producer speaks version {WIRE_VERSION} ({ours_size} B samples of {ours_type}): run the "
                f"same posegauge version on both sides"
            )
        elif peer_type != ours_type:
            why = (
                f"it carries {peer_type} ({peer_size} B samples), this producer {ours_type} ({ours_size} B); "
                f"the other side is not a posegauge producer of this stream"
            )
        else:
            why = (
                f"both speak wire version {WIRE_VERSION}, but its {peer_type} is {peer_size} B and this "
                f"producer's is {ours_size} B (or aligned differently): the other side defines the wire "
                f"type differently (another posegauge build, or a hand-written struct not matching wire.rs)"
            )
        return Incompatible(f"service {name} exists with an incompatible definition ({detail}): {why}; {doctor}", name)
    return Incompatible(
        f"service {name} exists with a QoS ({what} service) this producer cannot use ({detail}): it was created "
        f"by another posegauge version or another program; {doctor}",
        name,
    )


def open_channel(
    node: "iox2.Node",
    topic: str,
    leaf: str,
    payload_type: type,
    buffer: int,
    safe_overflow: bool,
) -> tuple["iox2.PortFactoryPublishSubscribe", "iox2.PortFactoryEvent"]:
    """Opens (or creates) the publish-subscribe and event services ``posegauge/<topic>/<leaf>``
    with exactly the QoS and attribute of wire.rs ``open_channel``.

    ``payload_type`` is a ``ctypes.Structure`` with a ``type_name()`` static method;
    ``buffer``/``safe_overflow`` are :data:`POSE_BUFFER`/``False`` for poses,
    :data:`METRICS_BUFFER`/``True`` for metrics and :data:`HEALTH_BUFFER`/``True`` for health. Raises :class:`Incompatible` when the existing
    service is defined differently, :class:`ProducerError` on any other failure.
    """
    validate_topic(topic)
    name = service_name(topic, leaf)
    try:
        sname = iox2.ServiceName.new(name)
        verifier = iox2.AttributeVerifier.new().require(
            iox2.AttributeKey.new(VERSION_ATTRIBUTE), iox2.AttributeValue.new(str(WIRE_VERSION))
        )
    except Exception as e:
        raise ProducerError(f"service name or attribute for {name}: {_detail(e)}", name) from e
    try:
        pubsub = (
            node.service_builder(sname)
            .publish_subscribe(payload_type)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(buffer)
            .history_size(0)
            .enable_safe_overflow(safe_overflow)
            .open_or_create_with_attributes(verifier)
        )
    except Exception as e:
        if any(m in _detail(e) for m in _INCOMPATIBLE_MARKERS):
            raise _incompatible(name, topic, payload_type, e, "publish-subscribe") from e
        raise ProducerError(f"cannot open the publish-subscribe service {name}: {_detail(e)}", name) from e
    try:
        event = (
            node.service_builder(sname)
            .event()
            .max_notifiers(MAX_NOTIFIERS)
            .max_listeners(MAX_LISTENERS)
            .max_nodes(MAX_NODES)
            .notifier_dropped_event(iox2.EventId.new(EVENT_NOTIFIER_DROPPED))
            .notifier_dead_event(iox2.EventId.new(EVENT_NOTIFIER_DEAD))
            .open_or_create_with_attributes(verifier)
        )
    except Exception as e:
        if any(m in _detail(e) for m in _INCOMPATIBLE_MARKERS):
            raise _incompatible(name, topic, payload_type, e, "event") from e
        raise ProducerError(f"cannot open the event service {name}: {_detail(e)}", name) from e
    return pubsub, event


# ---------------------------------------------------------------------------------------------
# Input validation (what evaluator/src/validate.rs would reject never reaches the wire).


def _floats(values: Iterable[float], n: int, what: str) -> list[float]:
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what}: expected {n} numbers ({e})") from None
    if len(out) != n:
        raise ValueError(f"{what}: expected {n} numbers, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} {out}: every component must be finite (no NaN or infinity)")
    return out


def _quaternion_norm(q: list[float]) -> float:
    """Scaled norm, as the evaluator computes it (large components do not overflow)."""
    scale = max(abs(v) for v in q)
    if scale == 0.0:
        return 0.0
    return scale * math.sqrt(sum((v / scale) ** 2 for v in q))


# ---------------------------------------------------------------------------------------------
# The producer.


class _Core:
    """The ports and state of one producer, kept apart from :class:`Producer` so that the
    garbage-collection finaliser can finish the stream without a reference to the producer."""

    def __init__(self, topic: str, stream: str, lossless: bool, connect_timeout_s: float) -> None:
        self.topic = topic
        self.stream = stream
        self.lossless = lossless
        self.connect_timeout_s = connect_timeout_s
        self.service = service_name(topic, stream)
        self.lock = threading.RLock()
        self.sequence = 0
        self.sent = 0
        self.last_stamp_ns: Optional[int] = None
        self.reset_pending = False
        self.connected = False  # lossless: a subscriber was seen before the first sample
        self.next_liveness_check = 0.0  # lossless: next dead-evaluator check, time.monotonic()
        self.ended = False  # end of stream sent
        self.closed = False  # ports released
        self.confirmed = False
        self.node = create_node(f"posegauge-py-{stream}")
        self.pubsub, self.event = open_channel(self.node, topic, stream, PoseSample, POSE_BUFFER, False)
        self.metrics_name = service_name(topic, "metrics")
        self.metrics_pubsub, self.metrics_event = open_channel(
            self.node, topic, "metrics", MetricsSnapshot, METRICS_BUFFER, True
        )
        try:
            # Never block inside iceoryx2: a lossless send retries itself, so that it can notice
            # a dead evaluator instead of waiting on its full buffer for ever (as replay.rs).
            self.publisher = (
                self.pubsub.publisher_builder().backpressure_strategy(iox2.BackpressureStrategy.DiscardData).create()
            )
            self.notifier = self.event.notifier_builder().create()
        except Exception as e:
            raise ProducerError(f"cannot create the publisher of {self.service}: {_detail(e)}", self.service) from e
        # Subscribed to metrics only at end of stream (a stream holds no metrics subscriber slot
        # while it runs; the evaluator connects new subscribers before every snapshot).
        self.metrics_subscriber = None
        self.data_event = iox2.EventId.new(EVENT_DATA)

    # -- transport -------------------------------------------------------------------------

    def subscribers(self) -> int:
        return self.pubsub.dynamic_config.number_of_subscribers

    def _send_once(self, sample: PoseSample) -> int:
        """Sends ``sample`` (stamped with ``publish_ns`` now) and notifies; returns how many
        subscribers received it."""
        sample.publish_ns = monotonic_ns()
        try:
            delivered = self.publisher.send_copy(sample)
        except Exception as e:
            raise ProducerError(f"send on {self.service}: {_detail(e)}", self.service) from e
        try:
            self.notifier.notify_with_custom_event_id(self.data_event)
        except Exception:
            pass  # a failed notification only delays the evaluator's wake-up to its next tick
        return int(delivered)

    def _cleanup_dead_nodes(self) -> None:
        try:
            self.node.try_cleanup_dead_nodes()
        except Exception:
            pass

    def _wait_for_evaluator(self) -> None:
        deadline = time.monotonic() + self.connect_timeout_s
        next_cleanup = time.monotonic()
        while self.subscribers() == 0:
            now = time.monotonic()
            if now > deadline:
                raise NoEvaluator(
                    f"no evaluator subscribed to {self.service} within {self.connect_timeout_s:g} s "
                    f"(start `posegauge listen --topic {self.topic}`)",
                    self.service,
                )
            if now >= next_cleanup:
                next_cleanup = now + 0.5
                self._cleanup_dead_nodes()
            time.sleep(0.005)
        try:
            self.publisher.update_connections()
        except Exception as e:
            raise ProducerError(f"connect to the evaluator on {self.service}: {_detail(e)}", self.service) from e
        self.connected = True

    def _send_lossless(self, sample: PoseSample) -> None:
        """Sends until every subscriber has the sample (same sequence number each time).

        The publisher discards rather than blocks (iceoryx2 ``DiscardData``), so a full buffer
        shows as a delivery count below the subscriber count; the sample is then sent again after
        a short back-off. Every 0.1 s of waiting dead nodes are cleaned up, so that a killed
        evaluator's subscriber disappears and :class:`EvaluatorGone` is raised.
        """
        next_cleanup: Optional[float] = None
        while True:
            delivered = self._send_once(sample)
            subscribers = self.subscribers()
            if subscribers == 0:
                raise EvaluatorGone(
                    f"the evaluator of {self.service} went away during a lossless stream", self.service
                )
            if delivered >= subscribers:
                return
            now = time.monotonic()
            if next_cleanup is None:
                next_cleanup = now + 0.1
            elif now >= next_cleanup:
                next_cleanup = now + 0.1
                self._cleanup_dead_nodes()
            time.sleep(50e-6)

    # -- operations ------------------------------------------------------------------------

    def check_open(self, what: str) -> None:
        if self.closed or self.ended:
            raise ProducerError(f"{what} on {self.service}: the producer has finished", self.service)

    def send(self, sample: PoseSample) -> None:
        with self.lock:
            self.check_open("send")
            sample.sequence = self.sequence
            if self.lossless:
                if not self.connected:
                    self._wait_for_evaluator()
                self._send_lossless(sample)
                self.sent += 1
                self.sequence += 1
                now = time.monotonic()
                if now >= self.next_liveness_check:
                    # A killed evaluator's buffer still takes 1024 samples (10 s at 100 Hz) before
                    # the retry loop notices: look for dead nodes twice a second.
                    self.next_liveness_check = now + 0.5
                    self._cleanup_dead_nodes()
                    if self.subscribers() == 0:
                        raise EvaluatorGone(
                            f"the evaluator of {self.service} went away during a lossless stream", self.service
                        )
            else:
                self._send_once(sample)
                self.sent += 1
                self.sequence += 1

    def send_end_of_stream(self, interrupted: bool, timeout_s: float) -> None:
        """Sends the end-of-stream marker until every subscriber has it (a full buffer drops it,
        and it must not be lost), or until ``timeout_s``."""
        with self.lock:
            if self.ended or self.closed:
                return
            try:
                # Before end of stream goes out, so the snapshot that shows it taken cannot be missed.
                self.metrics_subscriber = self.metrics_pubsub.subscriber_builder().create()
            except Exception as e:
                raise ProducerError(
                    f"cannot subscribe to {self.metrics_name}: {_detail(e)}", self.metrics_name
                ) from e
            marker = PoseSample(
                magic=POSE_MAGIC,
                version=WIRE_VERSION,
                flags=FLAG_END_OF_STREAM | (FLAG_INTERRUPTED if interrupted else 0),
                sequence=self.sequence,
                orientation_xyzw=(ctypes.c_double * 4)(0.0, 0.0, 0.0, 1.0),
                confidence=math.nan,
            )
            deadline = time.monotonic() + timeout_s
            next_cleanup = time.monotonic() + 0.1
            try:
                while True:
                    delivered = self._send_once(marker)
                    now = time.monotonic()
                    if delivered >= self.subscribers() or now > deadline:
                        break
                    if now >= next_cleanup:
                        next_cleanup = now + 0.1
                        self._cleanup_dead_nodes()
                    time.sleep(0.001)
            finally:
                self.ended = True

    def wait_confirmed(self, timeout_s: float) -> bool:
        """Waits until a metrics snapshot says this stream ended, or no subscriber is left, or
        ``timeout_s`` passed; returns whether the evaluator confirmed."""
        with self.lock:
            if self.closed:
                return self.confirmed
            # Only a snapshot showing this stream ended confirms: an evaluator stopped early
            # (SIGINT) sends its FINAL snapshot without having consumed the end of stream.
            wanted = _ENDED_FLAG[self.stream]
            deadline = time.monotonic() + timeout_s
            next_cleanup = time.monotonic() + 0.5
            while not self.confirmed:
                while True:
                    try:
                        received = self.metrics_subscriber.receive() if self.metrics_subscriber else None
                    except Exception:
                        received = None
                    if received is None:
                        break
                    try:
                        s = received.payload().contents
                        if s.magic == METRICS_MAGIC and s.version == WIRE_VERSION and s.flags & wanted:
                            self.confirmed = True
                    finally:
                        received.delete()  # return the sample at once (borrow limit 2)
                now = time.monotonic()
                if self.confirmed or self.subscribers() == 0 or now > deadline:
                    break
                if now >= next_cleanup:
                    next_cleanup = now + 0.5
                    self._cleanup_dead_nodes()
                time.sleep(0.005)
            return self.confirmed

    def release(self) -> None:
        """Releases the ports, then the service handles and the node."""
        with self.lock:
            if self.closed:
                return
            self.closed = True
            for port in ("metrics_subscriber", "notifier", "publisher"):
                obj = getattr(self, port, None)
                if obj is not None:
                    try:
                        obj.delete()
                    except Exception:
                        pass
                    setattr(self, port, None)
            self.pubsub = self.event = self.metrics_pubsub = self.metrics_event = None
            self.node = None

    def finish(self, interrupted: bool = False) -> bool:
        if self.closed:
            return self.confirmed
        try:
            self.send_end_of_stream(interrupted, END_OF_STREAM_TIMEOUT_S)
            return self.wait_confirmed(CONFIRM_TIMEOUT_S)
        finally:
            self.release()

    @staticmethod
    def finish_quietly(core: "_Core") -> None:
        """The finaliser: best-effort end of stream, never raises."""
        try:
            core.finish()
        except BaseException:
            pass


class Producer:
    """One stream (``"estimate"`` or ``"reference"``) of one posegauge topic.

    ``Producer(topic, stream="estimate", lossless=False, connect_timeout_s=30.0)`` opens (or
    creates) ``posegauge/<topic>/<stream>`` and ``posegauge/<topic>/metrics``.

    * ``lossless=False``: :meth:`send` never blocks; samples the evaluator could not take are
      dropped and it counts them from the gaps in the sequence numbers.
    * ``lossless=True``: the first :meth:`send` waits (up to ``connect_timeout_s``) for an
      evaluator, and every send blocks while the evaluator's buffer is full. Raises
      :class:`NoEvaluator` / :class:`EvaluatorGone`.

    End the stream with :meth:`finish` (or leave a ``with`` block); a producer that is garbage
    collected or still open at interpreter exit is finished best-effort.

    Raises :class:`ValueError` for a bad topic or stream, :class:`Incompatible` when a service
    exists with another wire version, layout or QoS, :class:`ProducerError` otherwise.
    """

    def __init__(
        self,
        topic: str,
        stream: str = "estimate",
        lossless: bool = False,
        connect_timeout_s: float = 30.0,
    ) -> None:
        validate_topic(topic)
        if stream not in _STREAMS:
            raise ValueError(f"invalid stream {stream!r}: expected 'estimate' or 'reference'")
        if not (isinstance(connect_timeout_s, Real) and math.isfinite(connect_timeout_s) and connect_timeout_s >= 0):
            raise ValueError(f"invalid connect_timeout_s {connect_timeout_s!r}: expected a finite number >= 0")
        self._core = _Core(topic, stream, bool(lossless), float(connect_timeout_s))
        self._finalizer = weakref.finalize(self, _Core.finish_quietly, self._core)

    # -- properties ------------------------------------------------------------------------

    @property
    def topic(self) -> str:
        """The topic."""
        return self._core.topic

    @property
    def stream(self) -> str:
        """``"estimate"`` or ``"reference"``."""
        return self._core.stream

    @property
    def service(self) -> str:
        """The pose service name, ``posegauge/<topic>/<stream>``."""
        return self._core.service

    @property
    def lossless(self) -> bool:
        """Whether sends block for the evaluator."""
        return self._core.lossless

    @property
    def sequence(self) -> int:
        """The sequence number of the next sample."""
        return self._core.sequence

    @property
    def sent(self) -> int:
        """Poses sent (end of stream excluded)."""
        return self._core.sent

    @property
    def subscribers(self) -> int:
        """Subscribers of the pose service now (0 once finished)."""
        core = self._core
        return 0 if core.closed else core.subscribers()

    @property
    def closed(self) -> bool:
        """Whether end of stream was sent (no more sends)."""
        return self._core.ended or self._core.closed

    @property
    def confirmed(self) -> bool:
        """Whether the evaluator confirmed end of stream (after :meth:`finish`)."""
        return self._core.confirmed

    # -- operations ------------------------------------------------------------------------

    def send(
        self,
        stamp_ns: int,
        position: Iterable[float],
        orientation_xyzw: Iterable[float],
        confidence: Optional[float] = None,
        monotonic_stamp: bool = False,
    ) -> None:
        """Publishes one pose (``world_from_body``) with the next sequence number.

        :param stamp_ns: stamp on the sensor clock, integer nanoseconds, ``|stamp| <= 2**62``,
            not earlier than the previous one of this stream unless :meth:`reset` was called.
        :param position: ``x y z`` metres, finite, ``|component| <= 1e8``.
        :param orientation_xyzw: quaternion ``x y z w``, finite, norm >= 1e-6 (the evaluator
            normalises it).
        :param confidence: the estimator's confidence (finite), or ``None``.
        :param monotonic_stamp: ``stamp_ns`` is on this host's ``CLOCK_MONOTONIC``; the report
            then has ``timing.estimator`` (sensor stamp -> publish).
        :raises ValueError: invalid input; nothing was sent.
        :raises ProducerError: finished producer or transport failure (lossless:
            :class:`NoEvaluator`, :class:`EvaluatorGone`).
        """
        self._core.check_open("send")
        if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, Integral):
            raise ValueError(f"stamp_ns {stamp_ns!r}: expected an integer number of nanoseconds")
        stamp = int(stamp_ns)
        if abs(stamp) > MAX_STAMP_NS:
            raise ValueError(f"stamp_ns {stamp}: |stamp| must be at most 2**62 ns (±146 years)")
        p = _floats(position, 3, "position")
        if any(abs(v) > MAX_POSITION_M for v in p):
            raise ValueError(f"position {p}: every |component| must be at most 1e8 m")
        q = _floats(orientation_xyzw, 4, "orientation_xyzw")
        if _quaternion_norm(q) < QUATERNION_NORM_MIN:
            raise ValueError(f"orientation_xyzw {q}: the quaternion is zero (norm below 1e-6)")
        flags = 0
        conf = math.nan
        if confidence is not None:
            try:
                conf = float(confidence)
            except (TypeError, ValueError):
                raise ValueError(f"confidence {confidence!r}: expected a number or None") from None
            if not math.isfinite(conf):
                raise ValueError(f"confidence {conf}: must be finite (or None)")
            flags |= FLAG_HAS_CONFIDENCE
        if monotonic_stamp:
            flags |= FLAG_MONOTONIC_STAMP
        core = self._core
        with core.lock:
            if core.reset_pending:
                flags |= FLAG_RESET
            elif core.last_stamp_ns is not None and stamp < core.last_stamp_ns:
                raise ValueError(
                    f"stamp_ns {stamp} is earlier than the previous stamp {core.last_stamp_ns} of "
                    f"{core.service}: call reset() first if the producer restarted or its clock jumped"
                )
            sample = PoseSample(
                magic=POSE_MAGIC,
                version=WIRE_VERSION,
                flags=flags,
                reserved=0,
                sequence=0,
                stamp_ns=stamp,
                publish_ns=0,
                position=(ctypes.c_double * 3)(*p),
                orientation_xyzw=(ctypes.c_double * 4)(*q),
                confidence=conf,
            )
            core.send(sample)
            core.last_stamp_ns = stamp
            core.reset_pending = False

    def reset(self) -> None:
        """The producer restarted or its clock jumped: the next pose starts a new segment (its
        stamp may be earlier than the previous one). Sequence numbers go on without a gap."""
        core = self._core
        with core.lock:
            core.check_open("reset")
            core.reset_pending = True

    def end_of_stream(self, interrupted: bool = False) -> None:
        """Sends end of stream (resent until every subscriber has it, at most 5 s) without
        waiting for the evaluator to confirm; :meth:`finish` then waits and releases the ports.

        Useful with two producers in one process (reference and estimate): send both ends of
        stream first, then finish both, as the evaluator's final confirmation comes only once
        every stream has ended. ``interrupted`` marks the stream as cut short.
        """
        self._core.send_end_of_stream(bool(interrupted), END_OF_STREAM_TIMEOUT_S)

    def finish(self, interrupted: bool = False) -> bool:
        """Ends the stream: sends end of stream (unless :meth:`end_of_stream` did), waits (up to
        5 s) until the evaluator's metrics say it consumed it or no evaluator is left, and
        releases the ports. Idempotent. Returns whether the evaluator confirmed.

        ``interrupted`` marks the stream as cut short (``FLAG_INTERRUPTED``): the evaluator then
        reports it incomplete.
        """
        self._finalizer.detach()
        return self._core.finish(bool(interrupted))

    def close(self) -> bool:
        """Same as :meth:`finish`."""
        return self.finish()

    def __enter__(self) -> "Producer":
        return self

    def __exit__(
        self,
        exc_type: Optional[Type[BaseException]],
        exc: Optional[BaseException],
        tb: Optional[TracebackType],
    ) -> None:
        if exc_type is None:
            self.finish()
        else:
            # The stream was cut by an exception: say so, and never mask the exception.
            try:
                self.finish(interrupted=True)
            except Exception:
                pass

    def __repr__(self) -> str:
        core = self._core
        state = "finished" if core.ended or core.closed else "open"
        mode = "lossless" if core.lossless else "lossy"
        return f"<Producer {core.service} {mode} {state}, next sequence {core.sequence}>"


# ---------------------------------------------------------------------------------------------
# The monitor.


def _level_name(level: int) -> str:
    """``ok``, ``warn`` or ``error`` (``unknown`` for another value), as wire.rs ``health_levels::name``."""
    return HEALTH_LEVELS[level] if 0 <= level < len(HEALTH_LEVELS) else "unknown"


def _rule_name(rule: int) -> str:
    """The rule's name (``unknown`` for another id), as wire.rs ``health_rules::name``."""
    return HEALTH_RULES[rule] if 0 <= rule < len(HEALTH_RULES) else "unknown"


class Monitor:
    """Reads a topic's live metrics and health events, e.g. on the robot next to the estimator.

    ``Monitor(topic)`` opens (or creates) ``posegauge/<topic>/metrics`` and
    ``posegauge/<topic>/health`` with exactly the QoS and attribute of wire.rs ``open_channel``
    (so it may start before or after the evaluator) and subscribes to both. It takes one
    subscriber slot of each (4 per service). It never blocks and installs no signal handler.

    * :meth:`latest_metrics`: the newest :class:`MetricsSnapshot` that arrived since the previous
      call, as a dict of field -> value, or ``None`` when none arrived.
    * :meth:`health_events`: every :class:`HealthEvent` that arrived since the previous call, oldest
      first, as dicts (``rule`` and ``level`` as names). A gap in ``sequence`` means the monitor
      fell more than :data:`HEALTH_BUFFER` events behind and the oldest were overwritten.

    Samples of another wire version or with a wrong magic are skipped. Raises
    :class:`ValueError` for a bad topic, :class:`Incompatible` when a service exists with another
    wire version, layout or QoS, :class:`ProducerError` otherwise.
    """

    def __init__(self, topic: str) -> None:
        validate_topic(topic)
        self._topic = topic
        self._lock = threading.Lock()
        self._closed = False
        self._metrics_subscriber = None
        self._health_subscriber = None
        self._node = create_node("posegauge-py-monitor")
        self._metrics_name = service_name(topic, "metrics")
        self._health_name = service_name(topic, "health")
        self._metrics_pubsub, self._metrics_event = open_channel(
            self._node, topic, "metrics", MetricsSnapshot, METRICS_BUFFER, True
        )
        self._health_pubsub, self._health_event = open_channel(
            self._node, topic, "health", HealthEvent, HEALTH_BUFFER, True
        )
        for name, pubsub, attr in (
            (self._metrics_name, self._metrics_pubsub, "_metrics_subscriber"),
            (self._health_name, self._health_pubsub, "_health_subscriber"),
        ):
            try:
                setattr(self, attr, pubsub.subscriber_builder().create())
            except Exception as e:
                self.close()
                raise ProducerError(f"cannot subscribe to {name}: {_detail(e)}", name) from e

    @property
    def topic(self) -> str:
        """The topic."""
        return self._topic

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    @staticmethod
    def _drain(subscriber, magic: int, convert) -> list:
        """Receives every waiting sample, converts the valid ones and returns each sample at once
        (the borrow limit is 2)."""
        out = []
        while True:
            try:
                received = subscriber.receive()
            except Exception:
                received = None
            if received is None:
                return out
            try:
                s = received.payload().contents
                if s.magic == magic and s.version == WIRE_VERSION:
                    out.append(convert(s))
            finally:
                received.delete()

    @staticmethod
    def _metrics_dict(s: MetricsSnapshot) -> dict:
        return {name: getattr(s, name) for name, _ in MetricsSnapshot._fields_}

    @staticmethod
    def _health_dict(s: HealthEvent) -> dict:
        return {
            "rule": _rule_name(s.rule),
            "level": _level_name(s.level),
            "previous_level": _level_name(s.previous_level),
            "value": s.value,
            "threshold": s.threshold,
            "stamp_ns": s.stamp_ns,
            "raised_ns": s.raised_ns,
            "sequence": s.sequence,
        }

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise ProducerError(f"{what} on topic {self._topic}: the monitor is closed")

    def latest_metrics(self) -> Optional[dict]:
        """Drains the metrics subscriber; returns the newest snapshot received as a dict of field
        -> value (``MetricsSnapshot`` field names, in order), or ``None`` when none arrived since
        the previous call."""
        with self._lock:
            self._check_open("latest_metrics")
            snapshots = self._drain(self._metrics_subscriber, METRICS_MAGIC, self._metrics_dict)
        return snapshots[-1] if snapshots else None

    def health_events(self) -> list:
        """Drains the health subscriber; returns the events received since the previous call,
        oldest first, as dicts with ``rule`` (name), ``level`` and ``previous_level`` (``"ok"``,
        ``"warn"``, ``"error"``), ``value`` and ``threshold`` (the rule's unit), ``stamp_ns``,
        ``raised_ns`` and ``sequence``."""
        with self._lock:
            self._check_open("health_events")
            return self._drain(self._health_subscriber, HEALTH_MAGIC, self._health_dict)

    def close(self) -> None:
        """Releases the subscribers, the service handles and the node. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for attr in ("_metrics_subscriber", "_health_subscriber"):
                port = getattr(self, attr, None)
                if port is not None:
                    try:
                        port.delete()
                    except Exception:
                        pass
                    setattr(self, attr, None)
            self._metrics_pubsub = self._metrics_event = None
            self._health_pubsub = self._health_event = None
            self._node = None

    def __enter__(self) -> "Monitor":
        return self

    def __exit__(
        self,
        exc_type: Optional[Type[BaseException]],
        exc: Optional[BaseException],
        tb: Optional[TracebackType],
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"<Monitor posegauge/{self._topic}/metrics + health, {state}>"
