/*
 * posegauge.hpp: header-only C++17 wrapper over the C API in posegauge.h.
 *
 *     posegauge::Producer est("robot1");                       // estimate stream, lossy
 *     est.send(stamp_ns, {x, y, z}, {qx, qy, qz, qw});         // throws posegauge::Error
 *     est.close();                                             // end of stream (or the destructor)
 *
 * Errors: every failure throws posegauge::Error (a std::runtime_error) whose what() is the
 * library's message (pg_last_error(), copied at once) and whose code() is the pg_error code (for
 * a failed constructor, pg_last_error_code()).
 *
 * Thread safety: a Producer belongs to the thread that opened it (iceoryx2's ports are not
 * thread-safe). Calling it from another thread, the destructor included, is refused by the
 * library with PG_ERR_WRONG_THREAD (never undefined behaviour): send, reset and close throw an
 * Error with that code, and a destructor running on another thread cannot close the producer (it
 * stays open until the process ends). So open, use and destroy a Producer on one thread; moving
 * the object to another thread is only useful to hand it back. The object itself has no lock:
 * never touch one Producer from two threads at once. Different Producers may be used from
 * different threads at the same time. Error messages are per thread.
 *
 * Blocking: with Delivery::Lossless the first send waits (up to 30 s) for an evaluator and a send
 * blocks while the evaluator's buffer is full; close (and so the destructor) waits up to 5 s for
 * the evaluator to take the end of stream.
 *
 * Only standard headers and posegauge.h; C++17; link with -lposegauge_publisher.
 */
#ifndef POSEGAUGE_HPP
#define POSEGAUGE_HPP

#include <array>
#include <cstddef>
#include <cstdint>
#include <ctime>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "posegauge.h"

namespace posegauge {

/* A failed posegauge call: what() is the library's message, code() the pg_error code (< 0). */
class Error : public std::runtime_error {
public:
    Error(pg_error code, const std::string& message) : std::runtime_error(message), code_(code) {}

    pg_error code() const noexcept { return code_; }

private:
    pg_error code_;
};

/* Which stream of the topic a Producer publishes (services posegauge/<topic>/estimate and
 * posegauge/<topic>/reference). */
enum class Stream { Estimate = PG_STREAM_ESTIMATE, Reference = PG_STREAM_REFERENCE };

/* Lossy: a send never blocks and the evaluator counts what it missed. Lossless: the first send
 * waits (up to 30 s) for an evaluator, and a send blocks while the evaluator's buffer is full. */
enum class Delivery { Lossy, Lossless };

/* One pose of the stream: world_from_body, stamp in nanoseconds on the sensor clock. The default
 * is the identity at stamp 0. Pose{stamp, {x, y, z}, {qx, qy, qz, qw}} builds one without
 * confidence (a constructor rather than aggregate initialisation, which -Wextra flags when the
 * last fields are left out). */
struct Pose {
    Pose() = default;
    Pose(std::int64_t stamp, const std::array<double, 3>& xyz, const std::array<double, 4>& q_xyzw,
         std::optional<double> conf = std::nullopt, bool on_monotonic_clock = false)
        : stamp_ns(stamp), position(xyz), orientation_xyzw(q_xyzw), confidence(conf),
          monotonic_stamp(on_monotonic_clock) {}

    std::int64_t stamp_ns = 0;                           /* non-decreasing per stream */
    std::array<double, 3> position{{0.0, 0.0, 0.0}};     /* metres, |component| <= 1e8 */
    std::array<double, 4> orientation_xyzw{{0.0, 0.0, 0.0, 1.0}}; /* unit quaternion x y z w */
    std::optional<double> confidence{};                  /* the estimator's confidence (finite) */
    bool monotonic_stamp = false; /* stamp_ns is on this host's CLOCK_MONOTONIC (see below) */

    /* Now on CLOCK_MONOTONIC, in nanoseconds: the clock a stamp must be on for monotonic_stamp
     * (the report then has timing.estimator, sensor stamp -> publish). */
    static std::int64_t monotonic_now_ns() noexcept {
        ::timespec ts{};
        ::clock_gettime(CLOCK_MONOTONIC, &ts);
        return static_cast<std::int64_t>(ts.tv_sec) * 1000000000 + static_cast<std::int64_t>(ts.tv_nsec);
    }

    /* The C struct of this pose. */
    pg_pose to_c() const noexcept {
        pg_pose p{};
        p.stamp_ns = stamp_ns;
        for (std::size_t i = 0; i < 3; ++i) {
            p.position[i] = position[i];
        }
        for (std::size_t i = 0; i < 4; ++i) {
            p.orientation_xyzw[i] = orientation_xyzw[i];
        }
        p.flags = 0;
        if (confidence) {
            p.confidence = *confidence;
            p.flags |= static_cast<std::uint32_t>(PG_POSE_HAS_CONFIDENCE);
        }
        if (monotonic_stamp) {
            p.flags |= static_cast<std::uint32_t>(PG_POSE_MONOTONIC_STAMP);
        }
        return p;
    }
};

namespace detail {

/* pg_last_error() of this thread, copied (it is valid only until the next pg_* call). */
inline std::string last_error() {
    const char* message = pg_last_error();
    return (message && *message) ? std::string(message) : std::string("posegauge: unknown error");
}

/* Throws Error when `rc`, the result of a pg_* call, is an error. A code this header does not
 * know (a newer library) becomes PG_ERR_INTERNAL: casting it to pg_error would be undefined. */
inline void check(int rc) {
    if (rc < 0) {
        pg_error code = rc >= PG_ERR_INTERNAL ? static_cast<pg_error>(rc) : PG_ERR_INTERNAL;
        throw Error(code, last_error());
    }
}

}  // namespace detail

/* One stream of one topic, open from construction to close() or destruction. Move-only. See the
 * top of this file for thread safety and blocking. */
class Producer {
public:
    /* Opens `stream` of `topic`; throws Error when that fails. */
    explicit Producer(const std::string& topic, Stream stream = Stream::Estimate,
                      Delivery delivery = Delivery::Lossy) {
        if (topic.find('\0') != std::string::npos) {
            // c_str() would cut the topic at the NUL and open another one.
            throw Error(PG_ERR_INVALID_ARGUMENT, "posegauge: the topic contains a NUL byte");
        }
        producer_ = pg_producer_open(topic.c_str(), static_cast<pg_stream>(stream),
                                     delivery == Delivery::Lossless ? 1 : 0);
        if (!producer_) {
            detail::check(pg_last_error_code() < 0 ? pg_last_error_code() : PG_ERR_INTERNAL);
        }
    }

    /* Closes the producer (end of stream) if still open; never throws. Errors are dropped: call
     * close() first to see them. */
    ~Producer() { close_quietly(); }

    Producer(const Producer&) = delete;
    Producer& operator=(const Producer&) = delete;

    /* The moved-from Producer is closed (every call but close() then throws). */
    Producer(Producer&& other) noexcept : producer_(std::exchange(other.producer_, nullptr)) {}

    /* Closes this producer (quietly, as the destructor does), then takes over `other`'s. */
    Producer& operator=(Producer&& other) noexcept {
        if (this != &other) {
            close_quietly();
            producer_ = std::exchange(other.producer_, nullptr);
        }
        return *this;
    }

    /* Publishes one pose with the next sequence number; throws Error (nothing was sent). */
    void send(const Pose& pose) {
        pg_pose p = pose.to_c();
        detail::check(pg_producer_send(open_handle("send"), &p));
    }

    /* Publishes a pose without confidence, stamped on the sensor clock. */
    void send(std::int64_t stamp_ns, const std::array<double, 3>& position,
              const std::array<double, 4>& orientation_xyzw) {
        send(Pose(stamp_ns, position, orientation_xyzw));
    }

    /* The estimator restarted or its clock jumped: the next pose starts a new segment (its stamp
     * may go back). Throws Error. */
    void reset() { detail::check(pg_producer_reset(open_handle("reset"))); }

    /* Sends end of stream, waits (up to 5 s) for the evaluator to take it, and frees the producer.
     * Idempotent: a closed or moved-from Producer does nothing. Throws Error when the library
     * reports one; the producer is then closed all the same, except on PG_ERR_WRONG_THREAD (the
     * call was refused: close it from its own thread). */
    void close() {
        if (!producer_) {
            return;
        }
        pg_producer* p = std::exchange(producer_, nullptr);
        int rc = pg_producer_close(p);
        if (rc == PG_ERR_WRONG_THREAD) {
            producer_ = p;
        }
        detail::check(rc);
    }

    /* Whether the producer is open (not closed, not moved from). */
    bool is_open() const noexcept { return producer_ != nullptr; }

    /* The C handle, for calls this wrapper lacks; null once closed. Do not close it yourself. */
    pg_producer* native_handle() const noexcept { return producer_; }

private:
    pg_producer* open_handle(const char* what) const {
        if (!producer_) {
            throw Error(PG_ERR_INVALID_ARGUMENT,
                        std::string("posegauge: ") + what + " on a closed or moved-from Producer");
        }
        return producer_;
    }

    void close_quietly() noexcept {
        if (producer_) {
            pg_producer_close(std::exchange(producer_, nullptr));
        }
    }

    pg_producer* producer_ = nullptr;
};

}  // namespace posegauge

#endif /* POSEGAUGE_HPP */
