/*
 * bad_input: the C API refuses bad input with the documented codes and messages, and never
 * crashes.
 *
 *     bad_input TOPIC        (a topic no other process uses; no evaluator needs to listen)
 *
 * Prints `ok: <what>` per check; exits 0 when every check passed, 1 with `FAIL: ...` on the first
 * one that did not, 2 on a usage error.
 *
 * C11: cc -std=c11 -Wall -Wextra -Werror -pedantic -pthread -I publisher/include bad_input.c \
 *          -L target/release -lposegauge_publisher
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "posegauge.h"

static int passed;

/* This thread's last error, copied (pg_last_error()'s pointer lasts until the next pg_* call). */
static _Thread_local char last_error[4096];

static const char *copy_last_error(void) {
    const char *m = pg_last_error();
    snprintf(last_error, sizeof last_error, "%s", m ? m : "(pg_last_error() returned NULL)");
    return last_error;
}

static const char *code_name(int code) {
    switch (code) {
    case PG_OK: return "PG_OK";
    case PG_ERR_INVALID_ARGUMENT: return "PG_ERR_INVALID_ARGUMENT";
    case PG_ERR_STAMP_ORDER: return "PG_ERR_STAMP_ORDER";
    case PG_ERR_NO_EVALUATOR: return "PG_ERR_NO_EVALUATOR";
    case PG_ERR_EVALUATOR_GONE: return "PG_ERR_EVALUATOR_GONE";
    case PG_ERR_INCOMPATIBLE: return "PG_ERR_INCOMPATIBLE";
    case PG_ERR_TRANSPORT: return "PG_ERR_TRANSPORT";
    case PG_ERR_WRONG_THREAD: return "PG_ERR_WRONG_THREAD";
    case PG_ERR_INTERNAL: return "PG_ERR_INTERNAL";
    default: return "an unknown code";
    }
}

static void ok(const char *what) {
    printf("ok: %s\n", what);
    fflush(stdout);
    ++passed;
}

/* Ends the test on the first failed check (from any thread). */
static void fail(const char *what, const char *detail) {
    fflush(stdout);
    fprintf(stderr, "FAIL: %s: %s (pg_last_error: \"%s\")\n", what, detail, last_error);
    exit(1);
}

/* `rc` must be `want`; with `want_message`, pg_last_error() must then be non-empty. */
static void expect_rc(const char *what, int rc, int want, int want_message) {
    char detail[256];
    copy_last_error();
    if (rc != want) {
        snprintf(detail, sizeof detail, "returned %d (%s), expected %d (%s)", rc, code_name(rc), want,
                 code_name(want));
        fail(what, detail);
    }
    if (want_message && last_error[0] == '\0') {
        fail(what, "pg_last_error() is empty after the error");
    }
    ok(what);
}

/* open must have failed with a message; `mention` (if not NULL) must be in the message. */
static void expect_open_refused(const char *what, pg_producer *p, const char *mention) {
    char detail[256];
    copy_last_error();
    if (p) {
        fail(what, "pg_producer_open returned a producer");
    }
    if (last_error[0] == '\0') {
        fail(what, "pg_last_error() is empty after the error");
    }
    if (mention && !strstr(last_error, mention)) {
        snprintf(detail, sizeof detail, "the message does not mention \"%.80s\"", mention);
        fail(what, detail);
    }
    ok(what);
}

/* A valid pose at `stamp_ns`. */
static pg_pose good_pose(int64_t stamp_ns) {
    pg_pose pose;
    memset(&pose, 0, sizeof pose);
    pose.stamp_ns = stamp_ns;
    pose.position[0] = 1.0;
    pose.position[1] = -2.0;
    pose.position[2] = 0.5;
    pose.orientation_xyzw[3] = 1.0;
    return pose;
}

static double now_ms(void) {
    struct timespec ts;
    timespec_get(&ts, TIME_UTC);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec / 1e6;
}

/* What the main thread's last error was before the other thread ran. */
static char main_error_before[4096];

/* Uses the main thread's producer from another thread. */
static void *other_thread(void *arg) {
    pg_producer *p = (pg_producer *)arg;
    pg_pose pose = good_pose(5000000000);
    const char *m = pg_last_error();
    if (!m || *m) {
        snprintf(last_error, sizeof last_error, "%s", m ? m : "(NULL)");
        fail("pg_last_error() is \"\" in a new thread", "it is not");
    }
    ok("pg_last_error() is \"\" in a new thread");
    expect_rc("send from another thread -> PG_ERR_WRONG_THREAD", pg_producer_send(p, &pose), PG_ERR_WRONG_THREAD, 1);
    expect_rc("reset from another thread -> PG_ERR_WRONG_THREAD", pg_producer_reset(p), PG_ERR_WRONG_THREAD, 1);
    expect_rc("close from another thread -> PG_ERR_WRONG_THREAD (refused, still open)", pg_producer_close(p),
              PG_ERR_WRONG_THREAD, 1);
    return NULL;
}

int main(int argc, char **argv) {
    const char *topic;
    pg_producer *p;
    pg_pose pose;
    char long_topic[301];
    char edge_topic[237];
    size_t topic_len;
    size_t i;
    int64_t t = 2000000000;
    pthread_t thread;
    double started;
    char what[256];

    if (argc != 2) {
        fprintf(stderr, "usage: bad_input TOPIC\n");
        return 2;
    }
    topic = argv[1];
    topic_len = strlen(topic);

    /* Before any error. */
    {
        const char *m = pg_last_error();
        if (!m || *m) {
            snprintf(last_error, sizeof last_error, "%s", m ? m : "(NULL)");
            fail("pg_last_error() is \"\" before any error", "it is not");
        }
        ok("pg_last_error() is \"\" before any error");
    }

    /* Bad topics and streams. */
    expect_open_refused("open with a NULL topic -> NULL", pg_producer_open(NULL, PG_STREAM_ESTIMATE, 0), NULL);
    expect_open_refused("open with topic \"\" -> NULL", pg_producer_open("", PG_STREAM_ESTIMATE, 0), "topic");
    expect_open_refused("open with topic \"a/b\" -> NULL", pg_producer_open("a/b", PG_STREAM_ESTIMATE, 0), "a/b");
    for (i = 0; i < 300; ++i) {
        long_topic[i] = (char)('0' + i % 10);
    }
    memcpy(long_topic, "long_topic_", 11);
    long_topic[300] = '\0';
    {
        /* The whole 300 characters, or (should the message shorten it) its first 40. */
        pg_producer *q = pg_producer_open(long_topic, PG_STREAM_ESTIMATE, 0);
        char prefix[41];
        copy_last_error();
        memcpy(prefix, long_topic, 40);
        prefix[40] = '\0';
        expect_open_refused("open with a 300-character topic -> NULL", q,
                            strstr(last_error, long_topic) ? long_topic : prefix);
    }
    expect_open_refused("open with topic \"\xc3\xbcmlaut\" (non-ASCII) -> NULL",
                        pg_producer_open("\xc3\xbcmlaut", PG_STREAM_REFERENCE, 0), "\xc3\xbcmlaut");
    expect_open_refused("open with stream (pg_stream)7 -> NULL", pg_producer_open(topic, (pg_stream)7, 0), NULL);

    /* The length limit of posegauge.h: 235 characters open, 236 do not. */
    if (topic_len < 235) {
        memset(edge_topic, 'x', sizeof edge_topic);
        memcpy(edge_topic, topic, topic_len);
        edge_topic[topic_len] = '_';
        edge_topic[235] = '\0';
        p = pg_producer_open(edge_topic, PG_STREAM_REFERENCE, 0);
        copy_last_error();
        if (!p) {
            fail("open with a 235-character topic", "refused");
        }
        ok("open with a 235-character topic -> a producer");
        expect_rc("close of the 235-character topic's producer -> 0", pg_producer_close(p), PG_OK, 0);
        edge_topic[235] = 'x';
        edge_topic[236] = '\0';
        expect_open_refused("open with a 236-character topic -> NULL",
                            pg_producer_open(edge_topic, PG_STREAM_REFERENCE, 0), NULL);
    }

    p = pg_producer_open(topic, PG_STREAM_ESTIMATE, 0);
    copy_last_error();
    if (!p) {
        fail("open of the test topic (lossy estimate stream)", "refused");
    }
    ok("open of the test topic (lossy estimate stream) -> a producer");

    /* NULL arguments. */
    pose = good_pose(t);
    expect_rc("send(NULL, &pose) -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(NULL, &pose), PG_ERR_INVALID_ARGUMENT, 1);
    expect_rc("send(p, NULL) -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, NULL), PG_ERR_INVALID_ARGUMENT, 1);

    /* Bad poses. */
    pose = good_pose(t);
    pose.position[1] = NAN;
    expect_rc("NaN position -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, &pose), PG_ERR_INVALID_ARGUMENT, 1);
    pose = good_pose(t);
    pose.orientation_xyzw[2] = HUGE_VAL;
    expect_rc("infinite quaternion component -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, &pose),
              PG_ERR_INVALID_ARGUMENT, 1);
    pose = good_pose(t);
    pose.orientation_xyzw[3] = 0.0;
    expect_rc("zero quaternion -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, &pose), PG_ERR_INVALID_ARGUMENT, 1);
    pose = good_pose(t);
    pose.position[2] = 1e9;
    expect_rc("position 1e9 -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, &pose), PG_ERR_INVALID_ARGUMENT, 1);
    pose = good_pose(t);
    pose.flags = PG_POSE_HAS_CONFIDENCE;
    pose.confidence = NAN;
    expect_rc("PG_POSE_HAS_CONFIDENCE with a NaN confidence -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, &pose),
              PG_ERR_INVALID_ARGUMENT, 1);
    pose = good_pose(t);
    pose.flags = 1u << 7;
    expect_rc("unknown flag bit 1u<<7 -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, &pose), PG_ERR_INVALID_ARGUMENT,
              1);

    /* Valid sends and stamp order. */
    pose = good_pose(t);
    expect_rc("valid send (lossy, no evaluator listening) -> 0", pg_producer_send(p, &pose), PG_OK, 0);
    pose = good_pose(t);
    pose.position[0] = -1e8;
    pose.flags = PG_POSE_HAS_CONFIDENCE;
    pose.confidence = 0.25;
    expect_rc("equal stamp, position -1e8 and a confidence -> 0", pg_producer_send(p, &pose), PG_OK, 0);
    pose = good_pose(t - 1);
    expect_rc("stamp going backwards -> PG_ERR_STAMP_ORDER", pg_producer_send(p, &pose), PG_ERR_STAMP_ORDER, 1);
    expect_rc("reset(p) -> 0", pg_producer_reset(p), PG_OK, 0);
    pose = good_pose(t - 1);
    expect_rc("after reset the same stamp -> 0", pg_producer_send(p, &pose), PG_OK, 0);
    expect_rc("reset(NULL) -> PG_ERR_INVALID_ARGUMENT", pg_producer_reset(NULL), PG_ERR_INVALID_ARGUMENT, 1);
    {
        /* Never a producer: the library must refuse it without reading it. */
        int not_a_producer = 0;
        pg_producer *foreign = (pg_producer *)(void *)&not_a_producer;
        pose = good_pose(t);
        expect_rc("send on a foreign pointer -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(foreign, &pose),
                  PG_ERR_INVALID_ARGUMENT, 1);
        expect_rc("close of a foreign pointer -> PG_ERR_INVALID_ARGUMENT", pg_producer_close(foreign),
                  PG_ERR_INVALID_ARGUMENT, 1);
        if (not_a_producer != 0) {
            fail("the foreign pointer", "the library wrote through it");
        }
    }

    /* Another thread: refused, and its errors are its own. */
    pose = good_pose(t);
    pg_producer_send(NULL, &pose);
    snprintf(main_error_before, sizeof main_error_before, "%s", copy_last_error());
    if (pthread_create(&thread, NULL, other_thread, p) != 0) {
        fail("pthread_create", "failed");
    }
    pthread_join(thread, NULL);
    if (strcmp(copy_last_error(), main_error_before) != 0) {
        fail("pg_last_error() is per thread", "the main thread's message changed while the other thread failed");
    }
    ok("pg_last_error() is per thread");
    pose = good_pose(t);
    expect_rc("send on the owning thread after the other thread's calls -> 0", pg_producer_send(p, &pose), PG_OK, 0);

    /* Close, then a stale handle. (The pointer is only passed back, never read: the library keeps
     * a registry of open handles. Nothing is opened from here on, so no new producer can reuse
     * the address.) */
    expect_rc("close(NULL) -> 0", pg_producer_close(NULL), PG_OK, 0);
    started = now_ms();
    {
        int rc = pg_producer_close(p);
        snprintf(what, sizeof what, "close(p) -> 0 (took %.0f ms, no evaluator)", now_ms() - started);
        expect_rc(what, rc, PG_OK, 0);
    }
    pose = good_pose(t);
    expect_rc("send after close -> PG_ERR_INVALID_ARGUMENT", pg_producer_send(p, &pose), PG_ERR_INVALID_ARGUMENT, 1);
    expect_rc("reset after close -> PG_ERR_INVALID_ARGUMENT", pg_producer_reset(p), PG_ERR_INVALID_ARGUMENT, 1);
    expect_rc("second close(p) -> PG_ERR_INVALID_ARGUMENT", pg_producer_close(p), PG_ERR_INVALID_ARGUMENT, 1);
    if (!strstr(last_error, "closed") && !strstr(last_error, "not an open producer")) {
        fail("the second close's message", "mentions neither \"closed\" nor \"not an open producer\"");
    }
    ok("the second close's message mentions \"closed\" or \"not an open producer\"");

    printf("all %d checks passed\n", passed);
    return 0;
}
