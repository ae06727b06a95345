#!/usr/bin/env python3
"""Replay two TUM trajectories to a live posegauge evaluator through posegauge_producer.

    python3 python/replay_tum.py --topic T --ref REF.txt --est EST.txt [--lossless] [--monotonic]
    python3 python/replay_tum.py --topic T --wrong-struct

* TUM lines: ``stamp x y z qx qy qz qw``, whitespace-separated, ``#`` comments; the stamp in
  decimal seconds becomes integer nanoseconds exactly (from its digits, never through a float;
  digits past the ninth decimal rounded half to even, as posegauge's readers do).
* One :class:`Producer` per stream; both streams merged in stamp order (reference first on a tie).
* Without ``--monotonic``: as fast as possible, with the file's stamps.
* With ``--monotonic``: the stamps are moved onto ``CLOCK_MONOTONIC`` by a whole number of
  seconds, the same for both streams (the trajectory starts 1 to 2 s in the future), and each
  pose is sent when the monotonic clock reaches its stamp (real time), flagged monotonic.
* ``--wrong-struct``: creates the pose services with a 96-byte payload under posegauge's type
  name, then waits (``--wrong-struct-wait`` s, default 20, or until killed), so that the
  evaluator's explanation of the incompatibility can be checked.

Prints ``published N reference and M estimate poses`` on stderr; exit status 0 on success, 1 with
the error message on failure.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import re
import sys
import time
from typing import Iterator, List, Optional, Tuple

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import posegauge_producer as pg  # noqa: E402

Pose = Tuple[int, List[float], List[float]]

_DECIMAL = re.compile(r"([+-]?)(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def parse_seconds_ns(token: str) -> int:
    """Decimal seconds (``12``, ``-0.5``, ``1403638158.1950969696``, ``1.4037e+09``) to integer
    nanoseconds, exactly: the digits are split at the decimal point and scaled as integers;
    digits past the ninth decimal are rounded half to even (as posegauge's ``parse_seconds_ns``).
    """
    m = _DECIMAL.fullmatch(token)
    if not m or not (m.group(2) or m.group(3)):
        raise ValueError(f"unparsable stamp {token!r} (expected a time in decimal seconds)")
    sign, whole, frac, exp = m.group(1), m.group(2), m.group(3) or "", m.group(4)
    mantissa = int((whole + frac) or "0")
    shift = (int(exp) if exp else 0) - len(frac) + 9
    if shift > 40:
        raise ValueError(f"stamp {token!r} is out of range for integer nanoseconds")
    if shift >= 0:
        ns = mantissa * 10**shift
    else:
        div = 10 ** (-shift)  # a power of ten >= 10: its half is exact
        q, r = divmod(mantissa, div)
        ns = q + (1 if r > div // 2 or (r == div // 2 and q % 2 == 1) else 0)
    ns = -ns if sign == "-" else ns
    if not -(2**63) <= ns < 2**63:
        raise ValueError(f"stamp {token!r} is out of range for integer nanoseconds (±9.2e9 s)")
    return ns


def _number(token: str, where: str) -> float:
    if not _NUMBER.fullmatch(token):
        raise ValueError(f"{where}: unparsable token {token!r} (expected a decimal number)")
    v = float(token)
    if not math.isfinite(v):
        raise ValueError(f"{where}: non-finite number {token!r}")
    return v


def read_tum(path: str) -> list[Pose]:
    """Reads a TUM trajectory: ``[(stamp_ns, [x, y, z], [qx, qy, qz, qw]), ...]``."""
    poses: list[Pose] = []
    with open(path, encoding="utf-8-sig") as f:
        for lineno, line in enumerate(f, 1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            fields = text.split()
            where = f"{path}:{lineno}"
            if len(fields) != 8:
                raise ValueError(f"{where}: expected 8 fields (stamp x y z qx qy qz qw), got {len(fields)}")
            try:
                stamp = parse_seconds_ns(fields[0])
            except ValueError as e:
                raise ValueError(f"{where}: {e}") from None
            values = [_number(t, where) for t in fields[1:]]
            poses.append((stamp, values[:3], values[3:]))
    if not poses:
        raise ValueError(f"{path}: no poses")
    return poses


def merged(reference: list[Pose], estimate: list[Pose]) -> Iterator[tuple[str, Pose]]:
    """Both trajectories in stamp order, the reference first on a tie (as replay.rs)."""
    i = j = 0
    while i < len(reference) or j < len(estimate):
        if j >= len(estimate) or (i < len(reference) and reference[i][0] <= estimate[j][0]):
            yield "reference", reference[i]
            i += 1
        else:
            yield "estimate", estimate[j]
            j += 1


class WrongPoseSample(ctypes.Structure):
    """A 96-byte payload (no confidence field) under posegauge's type name: the layout of an
    incompatible producer."""

    _fields_ = [(name, t) for name, t in pg.PoseSample._fields_ if name != "confidence"]

    @staticmethod
    def type_name() -> str:
        return pg.PoseSample.type_name()


def wrong_struct(topic: str, wait_s: float) -> None:
    """Creates both pose services with :class:`WrongPoseSample` and a publisher on each, then
    waits so that an evaluator can try to open them."""
    assert ctypes.sizeof(WrongPoseSample) == 96
    node = pg.create_node("posegauge-py-wrong-struct")
    ports = []
    for stream in ("reference", "estimate"):
        pubsub, _event = pg.open_channel(node, topic, stream, WrongPoseSample, pg.POSE_BUFFER, False)
        ports.append(pubsub.publisher_builder().create())
    print(
        f"created posegauge/{topic}/{{reference,estimate}} with a {ctypes.sizeof(WrongPoseSample)} B payload "
        f"named {WrongPoseSample.type_name()}; waiting {wait_s:g} s",
        file=sys.stderr,
    )
    time.sleep(wait_s)
    for p in ports:
        p.delete()


def replay(args: argparse.Namespace) -> tuple[int, int]:
    reference = read_tum(args.ref) if args.ref else []
    estimate = read_tum(args.est) if args.est else []
    if not reference and not estimate:
        raise ValueError("nothing to replay: give --ref and/or --est")
    offset_ns = 0
    if args.monotonic:
        first = min(t[0][0] for t in (reference, estimate) if t)
        now = pg.monotonic_ns()
        # Whole seconds, the same for both streams: ceil((now - first) / 1 s) + 1 s.
        offset_ns = (-(-(now - first) // 1_000_000_000) + 1) * 1_000_000_000
    producers: dict[str, pg.Producer] = {}
    counts = {"reference": 0, "estimate": 0}
    try:
        for stream, poses in (("reference", reference), ("estimate", estimate)):
            if poses:
                producers[stream] = pg.Producer(
                    args.topic, stream=stream, lossless=args.lossless, connect_timeout_s=args.connect_timeout
                )
        for stream, (stamp, position, orientation) in merged(reference, estimate):
            stamp += offset_ns
            if args.monotonic:
                while True:
                    wait = stamp - pg.monotonic_ns()
                    if wait <= 0:
                        break
                    time.sleep(wait / 1e9)
            producers[stream].send(stamp, position, orientation, monotonic_stamp=args.monotonic)
            counts[stream] += 1
        # Both ends of stream first, then wait for the confirmations: the evaluator's final
        # snapshot comes only once every stream has ended.
        for p in producers.values():
            p.end_of_stream()
        for p in producers.values():
            p.finish()
    except BaseException:
        for p in producers.values():
            try:
                p.finish(interrupted=True)
            except Exception:
                pass
        raise
    return counts["reference"], counts["estimate"]


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--topic", required=True, help="posegauge topic (services posegauge/TOPIC/...)")
    ap.add_argument("--ref", help="reference trajectory, TUM format")
    ap.add_argument("--est", help="estimate trajectory, TUM format")
    ap.add_argument("--lossless", action="store_true", help="wait for the evaluator and never drop a pose")
    ap.add_argument("--monotonic", action="store_true", help="stamps on CLOCK_MONOTONIC, real-time pacing")
    ap.add_argument("--connect-timeout", type=float, default=30.0, metavar="S", help="lossless: wait for the evaluator this long")
    ap.add_argument("--wrong-struct", action="store_true", help="publish a 96-byte payload under posegauge's type name")
    ap.add_argument("--wrong-struct-wait", type=float, default=20.0, metavar="S", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    try:
        if args.wrong_struct:
            wrong_struct(args.topic, args.wrong_struct_wait)
            return 0
        n_ref, n_est = replay(args)
    except (ValueError, OSError, pg.ProducerError) as e:
        print(f"replay_tum: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("replay_tum: interrupted", file=sys.stderr)
        return 130
    print(f"published {n_ref} reference and {n_est} estimate poses", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
