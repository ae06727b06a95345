/*
 * replay_tum: replays a reference and an estimate TUM file to a live evaluator through the C API.
 *
 *     replay_tum TOPIC REF.txt EST.txt [--lossless] [--rate X --t0 SECONDS]
 *
 * REF.txt or EST.txt may be `-`: that stream is not published (hardware in the loop: the
 * reference comes from `posegauge publish --ref`, this program is the estimator under test).
 * With --rate, the pose stamped s is sent when CLOCK_MONOTONIC reaches start + (s - t0) / X,
 * start being the moment both producers are open: the pace of `posegauge publish --rate X` whose
 * first stamp is t0.
 *
 * Reads both files (`stamp x y z qx qy qz qw` per line; blank lines and '#' comment lines skipped;
 * stamps in decimal seconds, at most 9 fraction digits, converted to nanoseconds exactly from the
 * digits, never through a double), opens one producer per stream, sends the two streams merged in
 * stamp order (reference first on equal stamps) as fast as possible, closes both (reference
 * first) and prints `published N reference and M estimate poses` on stderr. Exit status: 0 done,
 * 1 error (a bad line as file:line:column, or pg_last_error()), 2 usage.
 *
 * C99: cc -std=c99 -Wall -Wextra -Werror -pedantic -I publisher/include replay_tum.c \
 *          -L target/release -lposegauge_publisher
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "posegauge.h"

/* One pose and the line of its file, for errors at send time. */
typedef struct record {
    pg_pose pose;
    long line;
} record;

/* The poses of one file, in file order. */
typedef struct trajectory {
    const char *path;
    record *poses;
    size_t count;
    size_t capacity;
} trajectory;

/* The message of the first error. */
static char error_message[2048];

/* Copies pg_last_error() before a later pg_* call overwrites it; `path` and `line` (if > 0) say
 * which pose was refused. */
static void set_pg_error(const char *what, const char *path, long line) {
    const char *m = pg_last_error();
    if (!m || !*m) {
        m = "unknown error (pg_last_error() is empty)";
    }
    if (path && line > 0) {
        snprintf(error_message, sizeof error_message, "%s:%ld: %s: %s", path, line, what, m);
    } else {
        snprintf(error_message, sizeof error_message, "%s: %s", what, m);
    }
}

static int is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

static int is_digit(char c) {
    return c >= '0' && c <= '9';
}

/* Reads the whole file into a NUL-terminated buffer; NULL on error (error_message set). */
static char *read_file(const char *path, size_t *length) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    size_t len = 0;
    size_t cap = 0;
    if (!f) {
        snprintf(error_message, sizeof error_message, "%s: cannot open: %s", path, strerror(errno));
        return NULL;
    }
    for (;;) {
        size_t got;
        if (cap - len < 2) {
            size_t new_cap = cap ? cap * 2 : 65536;
            char *grown = (char *)realloc(buf, new_cap);
            if (!grown) {
                snprintf(error_message, sizeof error_message, "%s: out of memory", path);
                free(buf);
                fclose(f);
                return NULL;
            }
            buf = grown;
            cap = new_cap;
        }
        got = fread(buf + len, 1, cap - len - 1, f);
        len += got;
        if (got == 0) {
            break;
        }
    }
    if (ferror(f)) {
        snprintf(error_message, sizeof error_message, "%s: read error: %s", path, strerror(errno));
        free(buf);
        fclose(f);
        return NULL;
    }
    fclose(f);
    buf[len] = '\0';
    *length = len;
    return buf;
}

/* Stamp parse results. */
enum { STAMP_OK = 0, STAMP_MALFORMED, STAMP_TOO_PRECISE, STAMP_OUT_OF_RANGE };

/* Decimal seconds ("1305031102.160407", "-3", "12.", ".5") to integer nanoseconds, exactly. */
static int parse_stamp_ns(const char *s, int64_t *out) {
    const char *p = s;
    int negative = 0;
    int64_t seconds = 0;
    int64_t fraction = 0;
    int int_digits = 0;
    int frac_digits = 0;
    int i;
    if (*p == '+' || *p == '-') {
        negative = *p == '-';
        ++p;
    }
    for (; is_digit(*p); ++p, ++int_digits) {
        int d = *p - '0';
        if (seconds > (INT64_MAX - d) / 10) {
            return STAMP_OUT_OF_RANGE;
        }
        seconds = seconds * 10 + d;
    }
    if (*p == '.') {
        for (++p; is_digit(*p); ++p, ++frac_digits) {
            if (frac_digits < 9) {
                fraction = fraction * 10 + (*p - '0');
            }
        }
    }
    if (*p != '\0' || int_digits + frac_digits == 0) {
        return STAMP_MALFORMED;
    }
    if (frac_digits > 9) {
        return STAMP_TOO_PRECISE;
    }
    for (i = frac_digits; i < 9; ++i) {
        fraction *= 10;
    }
    if (seconds > (INT64_MAX - fraction) / 1000000000) {
        return STAMP_OUT_OF_RANGE;
    }
    *out = seconds * 1000000000 + fraction;
    if (negative) {
        *out = -*out;
    }
    return STAMP_OK;
}

/* Whether `s` is `word` (lower case) in any case. */
static int same_word(const char *s, const char *word) {
    for (; *s && *word; ++s, ++word) {
        char c = (*s >= 'A' && *s <= 'Z') ? (char)(*s - 'A' + 'a') : *s;
        if (c != *word) {
            return 0;
        }
    }
    return *s == '\0' && *word == '\0';
}

/* A finite decimal number (no hexadecimal, no nan/inf); 0 ok, -1 malformed, -2 not finite. */
static int parse_number(const char *s, double *out) {
    const char *p;
    char *end;
    int digits = 0;
    p = (*s == '+' || *s == '-') ? s + 1 : s;
    if (same_word(p, "nan") || same_word(p, "inf") || same_word(p, "infinity")) {
        return -2;
    }
    for (p = s; *p; ++p) {
        if (is_digit(*p)) {
            ++digits;
        } else if (!(*p == '+' || *p == '-' || *p == '.' || *p == 'e' || *p == 'E')) {
            return -1;
        }
    }
    if (digits == 0) {
        return -1;
    }
    errno = 0;
    *out = strtod(s, &end);
    if (end == s || *end != '\0') {
        return -1;
    }
    return isfinite(*out) ? 0 : -2;
}

static int push(trajectory *t, const record *r) {
    if (t->count == t->capacity) {
        size_t new_cap = t->capacity ? t->capacity * 2 : 1024;
        record *grown = (record *)realloc(t->poses, new_cap * sizeof *grown);
        if (!grown) {
            snprintf(error_message, sizeof error_message, "%s: out of memory", t->path);
            return -1;
        }
        t->poses = grown;
        t->capacity = new_cap;
    }
    t->poses[t->count++] = *r;
    return 0;
}

/* Parses one data line (NUL-terminated, no '\n'); 0 ok, 1 skipped (blank or comment), -1 error. */
static int parse_line(trajectory *t, char *text, long line) {
    static const char *const names[8] = {"stamp", "x", "y", "z", "qx", "qy", "qz", "qw"};
    char *field[8];
    int found = 0;
    int k;
    record r;
    char *p = text;
    while (is_space(*p)) {
        ++p;
    }
    if (*p == '\0' || *p == '#') {
        return 1;
    }
    while (*p) {
        char *start = p;
        while (*p && !is_space(*p)) {
            ++p;
        }
        if (found < 8) {
            field[found] = start;
        }
        ++found;
        if (*p) {
            *p++ = '\0';
        }
        while (is_space(*p)) {
            ++p;
        }
    }
    if (found != 8) {
        snprintf(error_message, sizeof error_message,
                 "%s:%ld: expected 8 columns (stamp x y z qx qy qz qw), found %d", t->path, line, found);
        return -1;
    }
    memset(&r, 0, sizeof r);
    r.line = line;
    switch (parse_stamp_ns(field[0], &r.pose.stamp_ns)) {
    case STAMP_OK:
        break;
    case STAMP_TOO_PRECISE:
        snprintf(error_message, sizeof error_message,
                 "%s:%ld:1: stamp \"%.64s\" has more than 9 fraction digits (nanoseconds)", t->path, line,
                 field[0]);
        return -1;
    case STAMP_OUT_OF_RANGE:
        snprintf(error_message, sizeof error_message,
                 "%s:%ld:1: stamp \"%.64s\" is out of range (|stamp| <= 9223372036.854775807 s)", t->path, line,
                 field[0]);
        return -1;
    default:
        snprintf(error_message, sizeof error_message,
                 "%s:%ld:1: bad stamp \"%.64s\" (expected decimal seconds such as 1305031102.160407)", t->path,
                 line, field[0]);
        return -1;
    }
    for (k = 1; k < 8; ++k) {
        double v = 0.0;
        int rc = parse_number(field[k], &v);
        if (rc != 0) {
            snprintf(error_message, sizeof error_message, "%s:%ld:%d: %s \"%.64s\" is %s", t->path, line, k + 1,
                     names[k], field[k], rc == -2 ? "not finite" : "not a decimal number");
            return -1;
        }
        if (k <= 3) {
            r.pose.position[k - 1] = v;
        } else {
            r.pose.orientation_xyzw[k - 4] = v;
        }
    }
    return push(t, &r);
}

/* Reads a TUM file into `t`; 0 ok, -1 error (error_message set). */
static int read_tum(trajectory *t, const char *path) {
    size_t length = 0;
    char *buf;
    char *p;
    char *end;
    long line = 0;
    memset(t, 0, sizeof *t);
    t->path = path;
    buf = read_file(path, &length);
    if (!buf) {
        return -1;
    }
    p = buf;
    end = buf + length;
    if (length >= 3 && memcmp(buf, "\xEF\xBB\xBF", 3) == 0) {
        p += 3; /* UTF-8 byte order mark */
    }
    while (p < end) {
        char *eol = (char *)memchr(p, '\n', (size_t)(end - p));
        if (!eol) {
            eol = end;
        }
        *eol = '\0';
        ++line;
        if (memchr(p, '\0', (size_t)(eol - p))) {
            snprintf(error_message, sizeof error_message, "%s:%ld: the line holds a NUL byte", path, line);
            free(buf);
            return -1;
        }
        if (parse_line(t, p, line) < 0) {
            free(buf);
            return -1;
        }
        p = eol + 1;
    }
    free(buf);
    return 0;
}

static int usage(void) {
    fprintf(stderr, "usage: replay_tum TOPIC REF.txt|- EST.txt|- [--lossless] [--rate X --t0 SECONDS]\n");
    return 2;
}

static int64_t monotonic_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

/* Waits until CLOCK_MONOTONIC reads `deadline_ns`: sleeps to 200 us before it, then spins, as
 * posegauge publish paces (shared/src/clock.rs), so that a benchmark of the two compares the
 * transport path and not two pacing methods (a process woken from sleep sends later than a
 * spinning one, and its peer's core may be idle deeper). */
static void sleep_until_ns(int64_t deadline_ns) {
    const int64_t spin_below_ns = 200000;
    if (deadline_ns - monotonic_ns() > spin_below_ns) {
        struct timespec ts;
        int64_t wake_ns = deadline_ns - spin_below_ns;
        ts.tv_sec = (time_t)(wake_ns / 1000000000);
        ts.tv_nsec = (long)(wake_ns % 1000000000);
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
        }
    }
    while (monotonic_ns() < deadline_ns) {
    }
}

int main(int argc, char **argv) {
    const char *positional[3] = {NULL, NULL, NULL};
    int npositional = 0;
    int lossless = 0;
    double rate = 0.0;
    int64_t t0_ns = 0;
    int has_t0 = 0;
    int64_t start_ns;
    int i;
    int status = 0;
    size_t r = 0;
    size_t e = 0;
    trajectory ref;
    trajectory est;
    pg_producer *ref_producer = NULL;
    pg_producer *est_producer = NULL;

    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--lossless") == 0) {
            lossless = 1;
        } else if (strcmp(argv[i], "--rate") == 0 && i + 1 < argc) {
            char *end = NULL;
            rate = strtod(argv[++i], &end);
            if (!end || *end != '\0' || !(rate > 0.0) || !isfinite(rate)) {
                fprintf(stderr, "replay_tum: --rate %s: expected a positive factor\n", argv[i]);
                return usage();
            }
        } else if (strcmp(argv[i], "--t0") == 0 && i + 1 < argc) {
            if (parse_stamp_ns(argv[++i], &t0_ns) != STAMP_OK) {
                fprintf(stderr, "replay_tum: --t0 %s: expected decimal seconds\n", argv[i]);
                return usage();
            }
            has_t0 = 1;
        } else if (strcmp(argv[i], "-") == 0 && npositional < 3) {
            positional[npositional++] = argv[i];
        } else if (argv[i][0] == '-' && argv[i][1] != '\0') {
            fprintf(stderr, "replay_tum: unknown option %s\n", argv[i]);
            return usage();
        } else if (npositional < 3) {
            positional[npositional++] = argv[i];
        } else {
            return usage();
        }
    }
    if (npositional != 3 || (rate > 0.0) != has_t0) {
        return usage();
    }

    memset(&ref, 0, sizeof ref);
    memset(&est, 0, sizeof est);
    if ((strcmp(positional[1], "-") != 0 && read_tum(&ref, positional[1]) < 0) ||
        (strcmp(positional[2], "-") != 0 && read_tum(&est, positional[2]) < 0)) {
        status = 1;
        goto done;
    }

    if (ref.path) {
        ref_producer = pg_producer_open(positional[0], PG_STREAM_REFERENCE, lossless);
        if (!ref_producer) {
            set_pg_error("opening the reference stream", NULL, 0);
            status = 1;
            goto done;
        }
    }
    if (est.path) {
        est_producer = pg_producer_open(positional[0], PG_STREAM_ESTIMATE, lossless);
        if (!est_producer) {
            set_pg_error("opening the estimate stream", NULL, 0);
            status = 1;
            goto done;
        }
    }
    start_ns = monotonic_ns();

    /* Merge by stamp; the reference goes first on equal stamps. */
    while (r < ref.count || e < est.count) {
        int take_ref = e == est.count || (r < ref.count && ref.poses[r].pose.stamp_ns <= est.poses[e].pose.stamp_ns);
        const record *rec = take_ref ? &ref.poses[r++] : &est.poses[e++];
        if (rate > 0.0) {
            sleep_until_ns(start_ns + (int64_t)((double)(rec->pose.stamp_ns - t0_ns) / rate));
        }
        if (pg_producer_send(take_ref ? ref_producer : est_producer, &rec->pose) < 0) {
            set_pg_error(take_ref ? "sending a reference pose" : "sending an estimate pose",
                         take_ref ? ref.path : est.path, rec->line);
            status = 1;
            goto done;
        }
    }

    /* End of stream, reference first. */
    {
        pg_producer *p = ref_producer;
        ref_producer = NULL;
        if (pg_producer_close(p) < 0) {
            set_pg_error("closing the reference stream", NULL, 0);
            status = 1;
            goto done;
        }
        p = est_producer;
        est_producer = NULL;
        if (pg_producer_close(p) < 0) {
            set_pg_error("closing the estimate stream", NULL, 0);
            status = 1;
            goto done;
        }
    }
    fprintf(stderr, "published %zu reference and %zu estimate poses\n", ref.count, est.count);

done:
    /* After an error: free what is still open (the message is already copied). */
    pg_producer_close(ref_producer);
    pg_producer_close(est_producer);
    if (status != 0) {
        fprintf(stderr, "replay_tum: %s\n", error_message);
    }
    free(ref.poses);
    free(est.poses);
    return status;
}
