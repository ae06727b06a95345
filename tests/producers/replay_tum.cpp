/*
 * replay_tum (C++): replays a reference and an estimate TUM file to a live evaluator through
 * posegauge.hpp.
 *
 *     replay_tum TOPIC REF.txt EST.txt [--lossless] [--monotonic]
 *
 * The same as replay_tum.c: `stamp x y z qx qy qz qw` per line, blank and '#' lines skipped,
 * stamps in decimal seconds (at most 9 fraction digits) converted to nanoseconds exactly from the
 * digits; both streams merged in stamp order (reference first on equal stamps), closed reference
 * first; `published N reference and M estimate poses` on stderr. Exit status: 0 done, 1 error,
 * 2 usage.
 *
 * --monotonic: the stamps move onto CLOCK_MONOTONIC by a whole number of seconds, the same for
 * both streams, so that the run starts about 1 s from now (offset_s = ceil((now - first) / 1 s)
 * + 1); each pose is sent when the monotonic clock reaches its stamp, flagged monotonic_stamp (the
 * report then has timing.estimator). Without it the poses go out as fast as possible.
 *
 * C++17: c++ -std=c++17 -Wall -Wextra -Werror -pedantic -I publisher/include replay_tum.cpp \
 *            -L target/release -lposegauge_publisher
 */
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <initializer_list>
#include <iostream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "posegauge.hpp"

namespace {

constexpr std::int64_t kNsPerS = 1000000000;

/* One pose and the line of its file, for errors at send time. */
struct Record {
    posegauge::Pose pose;
    long line;
};

struct Trajectory {
    std::string path;
    std::vector<Record> poses;
};

/* A bad input file or command line (not a posegauge::Error). */
class InputError : public std::runtime_error {
public:
    explicit InputError(const std::string& message) : std::runtime_error(message) {}
};

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

bool is_digit(char c) { return c >= '0' && c <= '9'; }

std::string at(const std::string& path, long line, int column = 0) {
    std::string s = path + ":" + std::to_string(line);
    if (column > 0) {
        s += ":" + std::to_string(column);
    }
    return s + ": ";
}

std::string quoted(const std::string& token) {
    return "\"" + (token.size() > 64 ? token.substr(0, 64) + "..." : token) + "\"";
}

enum class StampResult { Ok, Malformed, TooPrecise, OutOfRange };

/* Decimal seconds ("1305031102.160407", "-3", "12.", ".5") to integer nanoseconds, exactly. */
StampResult parse_stamp_ns(const std::string& token, std::int64_t& out) {
    constexpr std::int64_t kMax = std::numeric_limits<std::int64_t>::max();
    std::size_t i = 0;
    bool negative = false;
    if (i < token.size() && (token[i] == '+' || token[i] == '-')) {
        negative = token[i] == '-';
        ++i;
    }
    std::int64_t seconds = 0;
    int int_digits = 0;
    for (; i < token.size() && is_digit(token[i]); ++i, ++int_digits) {
        int d = token[i] - '0';
        if (seconds > (kMax - d) / 10) {
            return StampResult::OutOfRange;
        }
        seconds = seconds * 10 + d;
    }
    std::int64_t fraction = 0;
    int frac_digits = 0;
    if (i < token.size() && token[i] == '.') {
        for (++i; i < token.size() && is_digit(token[i]); ++i, ++frac_digits) {
            if (frac_digits < 9) {
                fraction = fraction * 10 + (token[i] - '0');
            }
        }
    }
    if (i != token.size() || int_digits + frac_digits == 0) {
        return StampResult::Malformed;
    }
    if (frac_digits > 9) {
        return StampResult::TooPrecise;
    }
    for (int k = frac_digits; k < 9; ++k) {
        fraction *= 10;
    }
    if (seconds > (kMax - fraction) / kNsPerS) {
        return StampResult::OutOfRange;
    }
    out = seconds * kNsPerS + fraction;
    if (negative) {
        out = -out;
    }
    return StampResult::Ok;
}

bool same_word(const std::string& s, std::size_t from, const char* word) {
    std::size_t n = std::strlen(word);
    if (s.size() - from != n) {
        return false;
    }
    for (std::size_t k = 0; k < n; ++k) {
        char c = s[from + k];
        if (c >= 'A' && c <= 'Z') {
            c = static_cast<char>(c - 'A' + 'a');
        }
        if (c != word[k]) {
            return false;
        }
    }
    return true;
}

/* A finite decimal number (no hexadecimal, no nan/inf): 0 ok, -1 malformed, -2 not finite. */
int parse_number(const std::string& token, double& out) {
    std::size_t from = (!token.empty() && (token[0] == '+' || token[0] == '-')) ? 1 : 0;
    if (same_word(token, from, "nan") || same_word(token, from, "inf") || same_word(token, from, "infinity")) {
        return -2;
    }
    int digits = 0;
    for (char c : token) {
        if (is_digit(c)) {
            ++digits;
        } else if (!(c == '+' || c == '-' || c == '.' || c == 'e' || c == 'E')) {
            return -1;
        }
    }
    if (digits == 0) {
        return -1;
    }
    char* end = nullptr;
    errno = 0;
    out = std::strtod(token.c_str(), &end);
    if (end != token.c_str() + token.size()) {
        return -1;
    }
    return std::isfinite(out) ? 0 : -2;
}

/* Appends the pose of one line to `t`; blank and comment lines add nothing. Throws InputError. */
void parse_line(Trajectory& t, const std::string& text, long line) {
    static const char* const names[8] = {"stamp", "x", "y", "z", "qx", "qy", "qz", "qw"};
    std::vector<std::string> fields;
    std::size_t i = 0;
    while (i < text.size() && is_space(text[i])) {
        ++i;
    }
    if (i == text.size() || text[i] == '#') {
        return;
    }
    while (i < text.size()) {
        std::size_t start = i;
        while (i < text.size() && !is_space(text[i])) {
            ++i;
        }
        fields.push_back(text.substr(start, i - start));
        while (i < text.size() && is_space(text[i])) {
            ++i;
        }
    }
    if (fields.size() != 8) {
        throw InputError(at(t.path, line) + "expected 8 columns (stamp x y z qx qy qz qw), found " +
                         std::to_string(fields.size()));
    }
    Record r{posegauge::Pose(), line};
    switch (parse_stamp_ns(fields[0], r.pose.stamp_ns)) {
    case StampResult::Ok:
        break;
    case StampResult::TooPrecise:
        throw InputError(at(t.path, line, 1) + "stamp " + quoted(fields[0]) +
                         " has more than 9 fraction digits (nanoseconds)");
    case StampResult::OutOfRange:
        throw InputError(at(t.path, line, 1) + "stamp " + quoted(fields[0]) +
                         " is out of range (|stamp| <= 9223372036.854775807 s)");
    case StampResult::Malformed:
        throw InputError(at(t.path, line, 1) + "bad stamp " + quoted(fields[0]) +
                         " (expected decimal seconds such as 1305031102.160407)");
    }
    for (int k = 1; k < 8; ++k) {
        double v = 0.0;
        int rc = parse_number(fields[static_cast<std::size_t>(k)], v);
        if (rc != 0) {
            throw InputError(at(t.path, line, k + 1) + names[k] + " " + quoted(fields[static_cast<std::size_t>(k)]) +
                             (rc == -2 ? " is not finite" : " is not a decimal number"));
        }
        if (k <= 3) {
            r.pose.position[static_cast<std::size_t>(k - 1)] = v;
        } else {
            r.pose.orientation_xyzw[static_cast<std::size_t>(k - 4)] = v;
        }
    }
    t.poses.push_back(r);
}

Trajectory read_tum(const std::string& path) {
    Trajectory t{path, {}};
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        throw InputError(path + ": cannot open: " + std::strerror(errno));
    }
    std::string text;
    long line = 0;
    while (std::getline(in, text)) {
        ++line;
        if (line == 1 && text.compare(0, 3, "\xEF\xBB\xBF") == 0) {
            text.erase(0, 3);  // UTF-8 byte order mark
        }
        if (text.find('\0') != std::string::npos) {
            throw InputError(at(path, line) + "the line holds a NUL byte");
        }
        parse_line(t, text, line);
    }
    if (in.bad()) {
        throw InputError(path + ": read error");
    }
    return t;
}

/* Sleeps until CLOCK_MONOTONIC reads `deadline_ns`. */
void sleep_until_monotonic(std::int64_t deadline_ns) {
    if (deadline_ns <= 0) {
        return;
    }
    ::timespec ts{};
    ts.tv_sec = static_cast<std::time_t>(deadline_ns / kNsPerS);
    ts.tv_nsec = static_cast<long>(deadline_ns % kNsPerS);
    while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
}

/* Moves every stamp by whole seconds so that the first one is 1 to 2 s from now on
 * CLOCK_MONOTONIC. */
void move_onto_monotonic(Trajectory& ref, Trajectory& est) {
    constexpr std::int64_t kMax = std::numeric_limits<std::int64_t>::max();
    if (ref.poses.empty() && est.poses.empty()) {
        return;
    }
    std::int64_t first = kMax;
    std::int64_t last = std::numeric_limits<std::int64_t>::min();
    for (const Trajectory* t : {&ref, &est}) {
        for (const Record& r : t->poses) {
            first = std::min(first, r.pose.stamp_ns);
            last = std::max(last, r.pose.stamp_ns);
        }
    }
    std::int64_t now = posegauge::Pose::monotonic_now_ns();
    if (first < 0 && now > kMax + first) {
        throw InputError("--monotonic: the stamps are too far from the monotonic clock");
    }
    std::int64_t behind = now - first;
    std::int64_t offset_s = behind / kNsPerS + (behind % kNsPerS > 0 ? 1 : 0) + 1;  // ceil, + 1 s
    if (offset_s > kMax / kNsPerS) {
        throw InputError("--monotonic: the stamps are too far from the monotonic clock");
    }
    std::int64_t offset_ns = offset_s * kNsPerS;
    // first + offset_ns is 1 to 2 s from now (>= 0), so only the top can overflow.
    if (offset_ns > 0 && last > kMax - offset_ns) {
        throw InputError("--monotonic: the stamps span too long for the monotonic clock");
    }
    for (Trajectory* t : {&ref, &est}) {
        for (Record& r : t->poses) {
            r.pose.stamp_ns += offset_ns;
            r.pose.monotonic_stamp = true;
        }
    }
}

int usage() {
    std::cerr << "usage: replay_tum TOPIC REF.txt EST.txt [--lossless] [--monotonic]\n";
    return 2;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<std::string> positional;
    bool lossless = false;
    bool monotonic = false;
    for (int i = 1; i < argc; ++i) {
        std::string arg = argv[i];
        if (arg == "--lossless") {
            lossless = true;
        } else if (arg == "--monotonic") {
            monotonic = true;
        } else if (arg.size() > 1 && arg[0] == '-') {
            std::cerr << "replay_tum: unknown option " << arg << "\n";
            return usage();
        } else {
            positional.push_back(arg);
        }
    }
    if (positional.size() != 3) {
        return usage();
    }
    const std::string& topic = positional[0];
    auto delivery = lossless ? posegauge::Delivery::Lossless : posegauge::Delivery::Lossy;

    try {
        Trajectory ref = read_tum(positional[1]);
        Trajectory est = read_tum(positional[2]);

        auto open = [&](posegauge::Stream stream, const char* name) {
            try {
                return posegauge::Producer(topic, stream, delivery);
            } catch (const posegauge::Error& e) {
                throw posegauge::Error(e.code(), std::string("opening the ") + name + " stream: " + e.what());
            }
        };
        posegauge::Producer ref_producer = open(posegauge::Stream::Reference, "reference");
        posegauge::Producer est_producer = open(posegauge::Stream::Estimate, "estimate");

        if (monotonic) {
            move_onto_monotonic(ref, est);
        }

        // Merge by stamp; the reference goes first on equal stamps.
        std::size_t r = 0;
        std::size_t e = 0;
        while (r < ref.poses.size() || e < est.poses.size()) {
            bool take_ref = e == est.poses.size() ||
                            (r < ref.poses.size() && ref.poses[r].pose.stamp_ns <= est.poses[e].pose.stamp_ns);
            const Record& rec = take_ref ? ref.poses[r++] : est.poses[e++];
            if (monotonic) {
                sleep_until_monotonic(rec.pose.stamp_ns);
            }
            try {
                (take_ref ? ref_producer : est_producer).send(rec.pose);
            } catch (const posegauge::Error& err) {
                throw posegauge::Error(err.code(), at(take_ref ? ref.path : est.path, rec.line) + "sending " +
                                                       (take_ref ? "a reference" : "an estimate") +
                                                       " pose: " + err.what());
            }
        }

        // End of stream, reference first.
        try {
            ref_producer.close();
        } catch (const posegauge::Error& err) {
            throw posegauge::Error(err.code(), std::string("closing the reference stream: ") + err.what());
        }
        try {
            est_producer.close();
        } catch (const posegauge::Error& err) {
            throw posegauge::Error(err.code(), std::string("closing the estimate stream: ") + err.what());
        }
        std::cerr << "published " << ref.poses.size() << " reference and " << est.poses.size()
                  << " estimate poses\n";
        return 0;
    } catch (const posegauge::Error& e) {
        std::cerr << "replay_tum: " << e.what() << "\n";
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "replay_tum: " << e.what() << "\n";
        return 1;
    }
}
