/*
 * posegauge.h: publish an estimator's poses to a live posegauge evaluator (`posegauge listen`).
 *
 * The library is libposegauge_publisher (.so and .a, built by `cargo build --release` into
 * target/release/). It speaks posegauge's wire contract (WIRE.md) over iceoryx2 shared memory:
 * one producer is one stream (estimate or reference) of one topic, with sequence numbers,
 * event notification and an explicit end of stream handled inside.
 *
 *     pg_producer *p = pg_producer_open("robot1", PG_STREAM_ESTIMATE, 0);
 *     if (!p) { fprintf(stderr, "%s\n", pg_last_error()); return 1; }
 *     pg_pose pose = { .stamp_ns = t, .position = {x, y, z}, .orientation_xyzw = {qx, qy, qz, qw} };
 *     if (pg_producer_send(p, &pose) < 0) fprintf(stderr, "%s\n", pg_last_error());
 *     pg_producer_close(p);
 *
 * Errors: functions returning int return PG_OK (0) or a negative pg_error code; pg_producer_open
 * returns NULL. pg_last_error() then says what went wrong in words and pg_last_error_code() gives
 * the code (also for a failed open). No Rust panic ever crosses this boundary (it becomes
 * PG_ERR_INTERNAL).
 *
 * Handles: a pg_producer pointer is an opaque token, never dereferenced and never reused. Every
 * call looks it up: a closed, never-opened or foreign handle is refused with
 * PG_ERR_INVALID_ARGUMENT (sending after close is an error, not undefined behaviour).
 *
 * Thread safety: a producer belongs to the thread that opened it (iceoryx2's ports are not
 * thread-safe); calling it from another thread is refused with PG_ERR_WRONG_THREAD. Different
 * producers may be used from different threads at the same time. The last error is per thread.
 *
 * Signals: the library installs no signal handler; a lossless send blocked on a full evaluator
 * buffer returns when the evaluator drains it or dies.
 *
 * Keep in step with publisher/src/ffi.rs: tests/c_api.rs compares the two.
 */
#ifndef POSEGAUGE_H
#define POSEGAUGE_H

#include <stdint.h>

/* The wire version (WIRE.md) this library speaks; an evaluator of another version refuses it. */
#define POSEGAUGE_WIRE_VERSION 2

#ifdef __cplusplus
extern "C" {
#endif

/* Opaque producer handle. */
typedef struct pg_producer pg_producer;

/* Which stream of the topic a producer publishes: services posegauge/<topic>/estimate and
 * posegauge/<topic>/reference. */
typedef enum pg_stream { PG_STREAM_ESTIMATE = 0, PG_STREAM_REFERENCE = 1 } pg_stream;

/* Bits of pg_pose.flags. */
enum {
    /* pg_pose.confidence holds the estimator's confidence (finite). */
    PG_POSE_HAS_CONFIDENCE = 1u << 0,
    /* pg_pose.stamp_ns is on this host's CLOCK_MONOTONIC: the report then has timing.estimator
     * (sensor stamp -> publish). */
    PG_POSE_MONOTONIC_STAMP = 1u << 1
};

/* Return codes (0 or negative). */
typedef enum pg_error {
    PG_OK = 0,
    /* NULL or closed handle, bad topic, non-finite or absurd pose, unknown flag, bad stream. */
    PG_ERR_INVALID_ARGUMENT = -1,
    /* The stamp is earlier than the previous one of this stream (call pg_producer_reset first). */
    PG_ERR_STAMP_ORDER = -2,
    /* Lossless: no evaluator subscribed within the connect timeout (30 s). */
    PG_ERR_NO_EVALUATOR = -3,
    /* Lossless: the evaluator went away (its process died or it left). */
    PG_ERR_EVALUATOR_GONE = -4,
    /* The service exists with another wire version, layout or QoS (see `posegauge doctor`). */
    PG_ERR_INCOMPATIBLE = -5,
    /* iceoryx2 refused an operation (shared memory, ports). */
    PG_ERR_TRANSPORT = -6,
    /* Called from a thread other than the one that opened the producer. */
    PG_ERR_WRONG_THREAD = -7,
    /* A bug in posegauge (a caught panic); the message says where. */
    PG_ERR_INTERNAL = -8
} pg_error;

/* One pose of the stream: world_from_body, stamp in nanoseconds on the sensor clock. */
typedef struct pg_pose {
    int64_t stamp_ns;            /* sensor stamp, ns; non-decreasing per stream */
    double position[3];          /* metres, |component| <= 1e8 */
    double orientation_xyzw[4];  /* unit quaternion x y z w (normalised by the evaluator) */
    double confidence;           /* read only with PG_POSE_HAS_CONFIDENCE */
    uint32_t flags;              /* PG_POSE_* bits */
} pg_pose;

/* Opens the `stream` of `topic` (1 to 235 ASCII letters, digits, '_', '-', '.').
 * lossless != 0: the first send waits (up to 30 s) for an evaluator, and a send blocks while the
 * evaluator's buffer is full. lossless == 0: never blocks; the evaluator counts what it missed.
 * Returns NULL on error (see pg_last_error). */
pg_producer *pg_producer_open(const char *topic, pg_stream stream, int lossless);

/* Publishes one pose with the next sequence number. 0 ok, < 0 error (nothing was sent). */
int pg_producer_send(pg_producer *producer, const pg_pose *pose);

/* The producer restarted or its clock jumped: the next pose starts a new segment (stamps may go
 * back). 0 ok, < 0 error. */
int pg_producer_reset(pg_producer *producer);

/* Sends end of stream, waits (up to 5 s) for the evaluator to take it, and frees the producer.
 * PG_ERR_TRANSPORT when the end of stream did not reach every evaluator within the 5 s.
 * NULL is a no-op (returns 0). The handle is invalid afterwards, whatever the result, except after
 * PG_ERR_INVALID_ARGUMENT (it was not an open producer) and PG_ERR_WRONG_THREAD (close it from
 * the thread that opened it). */
int pg_producer_close(pg_producer *producer);

/* The message of this thread's last call, "" when it succeeded. The string stays valid until
 * this thread's next pg_producer_* call. */
const char *pg_last_error(void);

/* The pg_error code of this thread's last call (PG_OK when it succeeded). */
int pg_last_error_code(void);

#ifdef __cplusplus
}
#endif

#endif /* POSEGAUGE_H */
