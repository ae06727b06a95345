//! The C API of `include/posegauge.h`: a [`Producer`] behind an opaque handle, for estimators
//! written in C or C++ (`include/posegauge.hpp` wraps it).
//!
//! Every entry point validates its pointers, checks that the handle is open (a registry of open
//! handles, so a closed or foreign pointer is an error rather than undefined behaviour) and used
//! from the thread that opened it, catches panics, and reports failures as a negative
//! [`pg_error`] code plus a per-thread message ([`pg_last_error`]). The header is checked against
//! these declarations by the tests below (layout, constants, function names).

#![allow(non_camel_case_types)]

use crate::producer::{OutPose, Producer, ProducerError, ProducerOptions};
use crate::replay::Delivery;
use posegauge_shared::wire::{Stream, WireError};
use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use std::thread::ThreadId;

/// `pg_stream`: which stream of the topic.
pub const PG_STREAM_ESTIMATE: c_int = 0;
/// `pg_stream`: the reference (ground truth).
pub const PG_STREAM_REFERENCE: c_int = 1;

/// `pg_pose.flags`: `confidence` holds a value.
pub const PG_POSE_HAS_CONFIDENCE: u32 = 1 << 0;
/// `pg_pose.flags`: `stamp_ns` is on this host's `CLOCK_MONOTONIC`.
pub const PG_POSE_MONOTONIC_STAMP: u32 = 1 << 1;
const PG_POSE_KNOWN: u32 = PG_POSE_HAS_CONFIDENCE | PG_POSE_MONOTONIC_STAMP;

/// Return codes of the C API (`pg_error` in the header).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum pg_error {
    /// Success.
    PG_OK = 0,
    /// NULL or closed handle, bad topic, non-finite or absurd pose, unknown flag, bad stream.
    PG_ERR_INVALID_ARGUMENT = -1,
    /// The stamp is earlier than the previous one of this stream.
    PG_ERR_STAMP_ORDER = -2,
    /// Lossless: no evaluator subscribed within the connect timeout.
    PG_ERR_NO_EVALUATOR = -3,
    /// Lossless: the evaluator went away.
    PG_ERR_EVALUATOR_GONE = -4,
    /// The service exists with another wire version, layout or QoS.
    PG_ERR_INCOMPATIBLE = -5,
    /// iceoryx2 refused an operation.
    PG_ERR_TRANSPORT = -6,
    /// Called from a thread other than the one that opened the producer.
    PG_ERR_WRONG_THREAD = -7,
    /// A caught panic.
    PG_ERR_INTERNAL = -8,
}

/// One pose (`pg_pose` in the header).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct pg_pose {
    /// Sensor stamp, nanoseconds.
    pub stamp_ns: i64,
    /// Position, metres.
    pub position: [f64; 3],
    /// Orientation quaternion `x y z w`.
    pub orientation_xyzw: [f64; 4],
    /// Confidence, read with `PG_POSE_HAS_CONFIDENCE`.
    pub confidence: f64,
    /// `PG_POSE_*` bits.
    pub flags: u32,
}

/// The C name of a handle. A handle is a token from a counter, never an address and never reused,
/// so a closed handle stays closed even after later opens.
pub enum pg_producer {}

/// An open producer: its box (as an address: iceoryx2's ports are not `Send`, so the registry
/// holds no reference to them, only the owner thread does) and that thread.
struct Entry {
    producer: usize,
    thread: ThreadId,
}

/// The open producers by handle.
static OPEN: Mutex<Option<HashMap<usize, Entry>>> = Mutex::new(None);
static NEXT_HANDLE: AtomicUsize = AtomicUsize::new(1);

thread_local! {
    static LAST_ERROR: RefCell<(CString, c_int)> = RefCell::new((CString::default(), 0));
}

fn set_error(message: &str, code: c_int) {
    // A message with an interior NUL keeps what comes before it.
    let text = CString::new(message.split('\0').next().unwrap_or_default()).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = (text, code));
}

fn clear_error() {
    LAST_ERROR.with(|e| {
        let mut e = e.borrow_mut();
        if e.1 != 0 {
            *e = (CString::default(), 0);
        }
    });
}

fn registry<R>(f: impl FnOnce(&mut HashMap<usize, Entry>) -> R) -> R {
    let mut guard = OPEN.lock().unwrap_or_else(PoisonError::into_inner);
    f(guard.get_or_insert_with(HashMap::new))
}

/// Runs `f`, turning a panic into `PG_ERR_INTERNAL` and an error into its code and message.
fn guarded(what: &str, f: impl FnOnce() -> Result<(), (pg_error, String)>) -> c_int {
    clear_error();
    let (code, message) = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => return pg_error::PG_OK as c_int,
        Ok(Err((code, message))) => (code, message),
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            (pg_error::PG_ERR_INTERNAL, format!("internal error (a bug in posegauge, please report it): {why}"))
        }
    };
    set_error(&format!("{what}: {message}"), code as c_int);
    code as c_int
}

fn code_of(e: &ProducerError) -> pg_error {
    match e {
        ProducerError::InvalidPose { .. } => pg_error::PG_ERR_INVALID_ARGUMENT,
        ProducerError::StampOrder { .. } => pg_error::PG_ERR_STAMP_ORDER,
        ProducerError::NoEvaluator(_) => pg_error::PG_ERR_NO_EVALUATOR,
        ProducerError::EvaluatorGone(_) => pg_error::PG_ERR_EVALUATOR_GONE,
        ProducerError::Wire(WireError::InvalidTopic { .. }) => pg_error::PG_ERR_INVALID_ARGUMENT,
        ProducerError::Wire(WireError::Incompatible(_)) => pg_error::PG_ERR_INCOMPATIBLE,
        ProducerError::Wire(WireError::Ipc { .. }) | ProducerError::Port { .. } | ProducerError::Interrupted => {
            pg_error::PG_ERR_TRANSPORT
        }
    }
}

fn failed(e: ProducerError) -> (pg_error, String) {
    (code_of(&e), e.to_string())
}

fn invalid(message: impl Into<String>) -> (pg_error, String) {
    (pg_error::PG_ERR_INVALID_ARGUMENT, message.into())
}

/// The producer behind an open `handle`, when called from its own thread.
fn checked(handle: *mut pg_producer) -> Result<*mut Producer, (pg_error, String)> {
    if handle.is_null() {
        return Err(invalid("producer is NULL"));
    }
    let Some((producer, thread)) = registry(|open| open.get(&(handle as usize)).map(|e| (e.producer, e.thread))) else {
        return Err(invalid("not an open producer (closed already, or not returned by pg_producer_open)"));
    };
    if thread != std::thread::current().id() {
        return Err((pg_error::PG_ERR_WRONG_THREAD, "the producer belongs to the thread that opened it".into()));
    }
    Ok(producer as *mut Producer)
}

/// Runs `f` on the open producer behind `handle`.
fn with_producer(
    handle: *mut pg_producer,
    f: impl FnOnce(&mut Producer) -> Result<(), (pg_error, String)>,
) -> Result<(), (pg_error, String)> {
    let producer = checked(handle)?;
    // SAFETY: the box is live while registered and only freed by pg_producer_close, which (like
    // this call) runs on the producer's own thread: nothing frees or aliases it meanwhile.
    f(unsafe { &mut *producer })
}

/// Opens `stream` of `topic`; NULL on error (see [`pg_last_error`]).
///
/// # Safety
/// `topic` is NULL or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pg_producer_open(topic: *const c_char, stream: c_int, lossless: c_int) -> *mut pg_producer {
    let mut out = std::ptr::null_mut();
    guarded("pg_producer_open", || {
        if topic.is_null() {
            return Err(invalid("topic is NULL"));
        }
        // SAFETY: the caller passes a NUL-terminated string.
        let topic = unsafe { CStr::from_ptr(topic) };
        let topic = topic.to_str().map_err(|_| invalid(format!("invalid topic {topic:?}: not UTF-8")))?;
        let stream = match stream {
            PG_STREAM_ESTIMATE => Stream::Estimate,
            PG_STREAM_REFERENCE => Stream::Reference,
            other => {
                return Err(invalid(format!(
                    "invalid stream {other}: PG_STREAM_ESTIMATE (0) or PG_STREAM_REFERENCE (1)"
                )));
            }
        };
        let opts = ProducerOptions {
            delivery: if lossless != 0 { Delivery::Lossless } else { Delivery::Lossy },
            node_name: "posegauge-c-producer".into(),
            ..ProducerOptions::default()
        };
        let producer = Producer::open(topic, stream, opts).map_err(failed)?;
        let token = NEXT_HANDLE.fetch_add(1, Ordering::Relaxed);
        let entry = Entry { producer: Box::into_raw(Box::new(producer)) as usize, thread: std::thread::current().id() };
        registry(|open| open.insert(token, entry));
        // An opaque token, never dereferenced by C.
        out = token as *mut pg_producer;
        Ok(())
    });
    out
}

/// Publishes one pose. 0 ok, < 0 error.
///
/// # Safety
/// `pose` is NULL or points to a `pg_pose`; `producer` may be anything (it is a token, looked up).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn pg_producer_send(producer: *mut pg_producer, pose: *const pg_pose) -> c_int {
    guarded("pg_producer_send", || {
        with_producer(producer, |producer| {
            if pose.is_null() {
                return Err(invalid("pose is NULL"));
            }
            // SAFETY: the caller passes a valid pg_pose; every bit pattern of its fields is a value.
            let p = unsafe { std::ptr::read_unaligned(pose) };
            if p.flags & !PG_POSE_KNOWN != 0 {
                return Err(invalid(format!(
                    "unknown flag bits {:#x} (PG_POSE_HAS_CONFIDENCE | PG_POSE_MONOTONIC_STAMP only)",
                    p.flags & !PG_POSE_KNOWN
                )));
            }
            let out = OutPose {
                position: p.position,
                orientation_xyzw: p.orientation_xyzw,
                confidence: (p.flags & PG_POSE_HAS_CONFIDENCE != 0).then_some(p.confidence),
                monotonic_stamp: p.flags & PG_POSE_MONOTONIC_STAMP != 0,
            };
            producer.send(p.stamp_ns, &out).map_err(failed)
        })
    })
}

/// The next pose starts a new segment. 0 ok, < 0 error.
#[unsafe(no_mangle)]
pub extern "C" fn pg_producer_reset(producer: *mut pg_producer) -> c_int {
    guarded("pg_producer_reset", || {
        with_producer(producer, |producer| {
            producer.reset();
            Ok(())
        })
    })
}

/// Ends the stream and frees the producer; NULL is a no-op.
#[unsafe(no_mangle)]
pub extern "C" fn pg_producer_close(producer: *mut pg_producer) -> c_int {
    if producer.is_null() {
        clear_error();
        return pg_error::PG_OK as c_int;
    }
    guarded("pg_producer_close", || {
        let boxed = checked(producer)?;
        registry(|open| open.remove(&(producer as usize)));
        // SAFETY: the box was registered (so live) and is unregistered now, on its own thread:
        // this is its only owner.
        let boxed = unsafe { Box::from_raw(boxed) };
        let service = boxed.service().to_string();
        let ended = boxed.finish().map_err(failed)?;
        if !ended.delivered {
            return Err((
                pg_error::PG_ERR_TRANSPORT,
                format!("{service}: end of stream did not reach every evaluator within 5 s"),
            ));
        }
        Ok(())
    })
}

/// The message of this thread's last failed call, `""` when its last call succeeded.
#[unsafe(no_mangle)]
pub extern "C" fn pg_last_error() -> *const c_char {
    // The CString lives in this thread's storage until the thread's next call that can fail.
    LAST_ERROR.with(|e| e.borrow().0.as_ptr())
}

/// The code of this thread's last failed call, `PG_OK` when its last call succeeded.
#[unsafe(no_mangle)]
pub extern "C" fn pg_last_error_code() -> c_int {
    LAST_ERROR.with(|e| e.borrow().1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = include_str!("../include/posegauge.h");

    /// `NAME = VALUE` of the header's enums (C integer literals, `1u << n` included).
    fn header_constant(name: &str) -> i64 {
        let at = HEADER.find(&format!("{name} =")).unwrap_or_else(|| panic!("{name} is not in posegauge.h"));
        let rest = &HEADER[at + name.len() + 2..];
        let value = rest.split([',', '\n', '}']).next().unwrap_or_default().trim();
        if let Some((base, shift)) = value.split_once("<<") {
            let base: i64 = base.trim().trim_end_matches('u').parse().expect("shift base");
            return base << shift.trim().parse::<u32>().expect("shift");
        }
        value.parse().unwrap_or_else(|_| panic!("{name} = {value:?} is not a number"))
    }

    #[test]
    fn the_header_constants_are_the_rust_ones() {
        let version = HEADER.split("#define POSEGAUGE_WIRE_VERSION").nth(1).and_then(|r| r.split_whitespace().next());
        assert_eq!(version, Some(posegauge_shared::wire::WIRE_VERSION.to_string().as_str()));
        assert_eq!(header_constant("PG_STREAM_ESTIMATE"), i64::from(PG_STREAM_ESTIMATE));
        assert_eq!(header_constant("PG_STREAM_REFERENCE"), i64::from(PG_STREAM_REFERENCE));
        assert_eq!(header_constant("PG_POSE_HAS_CONFIDENCE"), i64::from(PG_POSE_HAS_CONFIDENCE));
        assert_eq!(header_constant("PG_POSE_MONOTONIC_STAMP"), i64::from(PG_POSE_MONOTONIC_STAMP));
        use pg_error::*;
        for (name, code) in [
            ("PG_OK", PG_OK),
            ("PG_ERR_INVALID_ARGUMENT", PG_ERR_INVALID_ARGUMENT),
            ("PG_ERR_STAMP_ORDER", PG_ERR_STAMP_ORDER),
            ("PG_ERR_NO_EVALUATOR", PG_ERR_NO_EVALUATOR),
            ("PG_ERR_EVALUATOR_GONE", PG_ERR_EVALUATOR_GONE),
            ("PG_ERR_INCOMPATIBLE", PG_ERR_INCOMPATIBLE),
            ("PG_ERR_TRANSPORT", PG_ERR_TRANSPORT),
            ("PG_ERR_WRONG_THREAD", PG_ERR_WRONG_THREAD),
            ("PG_ERR_INTERNAL", PG_ERR_INTERNAL),
        ] {
            assert_eq!(header_constant(name), code as i64, "{name}");
        }
    }

    #[test]
    fn the_header_pose_struct_has_the_rust_layout() {
        let start = HEADER.find("typedef struct pg_pose {").expect("pg_pose in the header");
        let body = &HEADER[start..];
        let body = &body[body.find('{').expect("{") + 1..body.find('}').expect("}")];
        // Declarations `type name[n];`, comments stripped, laid out by C's rules.
        let mut offset = 0usize;
        let mut fields = Vec::new();
        for decl in body.lines().map(|l| l.split("/*").next().unwrap_or_default().trim()).filter(|l| !l.is_empty()) {
            let decl = decl.trim_end_matches(';');
            let (ty, name) = decl.rsplit_once(' ').expect("type and name");
            let (name, count) = match name.split_once('[') {
                Some((n, c)) => (n, c.trim_end_matches(']').parse::<usize>().expect("array length")),
                None => (name, 1),
            };
            let size = match ty.trim() {
                "int64_t" | "double" => 8,
                "uint32_t" => 4,
                other => panic!("type {other} of {name} is not handled"),
            };
            offset = offset.div_ceil(size) * size;
            fields.push((name.to_string(), offset, size * count));
            offset += size * count;
        }
        let rust = [
            ("stamp_ns", core::mem::offset_of!(pg_pose, stamp_ns), 8),
            ("position", core::mem::offset_of!(pg_pose, position), 24),
            ("orientation_xyzw", core::mem::offset_of!(pg_pose, orientation_xyzw), 32),
            ("confidence", core::mem::offset_of!(pg_pose, confidence), 8),
            ("flags", core::mem::offset_of!(pg_pose, flags), 4),
        ];
        let rust: Vec<(String, usize, usize)> = rust.iter().map(|(n, o, s)| (n.to_string(), *o, *s)).collect();
        assert_eq!(fields, rust);
        assert_eq!(offset.div_ceil(8) * 8, core::mem::size_of::<pg_pose>());
    }

    #[test]
    fn the_header_declares_exactly_the_exported_functions() {
        let declared: Vec<&str> = HEADER
            .lines()
            .filter(|l| !l.trim_start().starts_with('*') && l.contains("pg_") && l.contains('(') && l.ends_with(';'))
            .filter_map(|l| l.split('(').next()?.rsplit([' ', '*']).next())
            .collect();
        let exported = [
            "pg_producer_open",
            "pg_producer_send",
            "pg_producer_reset",
            "pg_producer_close",
            "pg_last_error",
            "pg_last_error_code",
        ];
        assert_eq!(declared, exported, "posegauge.h declarations vs ffi.rs #[no_mangle] functions");
        // And this file exports just those (each `pub unsafe extern "C" fn` / `pub extern "C" fn`).
        let source = include_str!("ffi.rs");
        let defined: Vec<&str> = source
            .lines()
            .filter_map(|l| l.split_once("extern \"C\" fn ").map(|(_, r)| r.split('(').next().unwrap_or_default()))
            .collect();
        assert_eq!(defined, exported);
    }

    fn pose(stamp_ns: i64) -> pg_pose {
        pg_pose {
            stamp_ns,
            position: [1.0, 2.0, 3.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            confidence: 0.0,
            flags: 0,
        }
    }

    fn last_error() -> String {
        // SAFETY: pg_last_error returns a valid NUL-terminated string.
        unsafe { CStr::from_ptr(pg_last_error()) }.to_string_lossy().into_owned()
    }

    #[test]
    fn bad_input_is_an_error_code_and_a_message_never_a_crash() {
        let topic = CString::new(format!("ffi-unit-{}", std::process::id())).expect("topic");
        // SAFETY: valid arguments and handles throughout; the invalid ones are what is tested.
        unsafe {
            assert!(pg_producer_open(std::ptr::null(), PG_STREAM_ESTIMATE, 0).is_null());
            assert!(last_error().contains("topic is NULL"), "{}", last_error());
            let bad = CString::new("a/b").expect("topic");
            assert!(pg_producer_open(bad.as_ptr(), PG_STREAM_ESTIMATE, 0).is_null());
            assert!(last_error().contains("invalid topic \"a/b\""), "{}", last_error());
            assert!(pg_producer_open(topic.as_ptr(), 7, 0).is_null());
            let p = pg_producer_open(topic.as_ptr(), PG_STREAM_ESTIMATE, 0);
            assert!(!p.is_null(), "{}", last_error());
            assert_eq!(last_error(), "");
            assert_eq!(pg_producer_send(p, &pose(10)), 0);
            let nan = pg_pose { position: [f64::NAN, 0.0, 0.0], ..pose(20) };
            assert_eq!(pg_producer_send(p, &nan), pg_error::PG_ERR_INVALID_ARGUMENT as c_int);
            assert!(last_error().contains("non-finite"), "{}", last_error());
            let flags = pg_pose { flags: 1 << 7, ..pose(20) };
            assert_eq!(pg_producer_send(p, &flags), pg_error::PG_ERR_INVALID_ARGUMENT as c_int);
            let confidence = pg_pose { flags: PG_POSE_HAS_CONFIDENCE, confidence: f64::NAN, ..pose(20) };
            assert_eq!(pg_producer_send(p, &confidence), pg_error::PG_ERR_INVALID_ARGUMENT as c_int);
            assert_eq!(pg_producer_send(p, &pose(5)), pg_error::PG_ERR_STAMP_ORDER as c_int);
            assert_eq!(pg_producer_reset(p), 0);
            assert_eq!(pg_producer_send(p, &pose(5)), 0);
            let other_thread = p as usize;
            let code = std::thread::spawn(move || pg_producer_send(other_thread as *mut pg_producer, &pose(6)))
                .join()
                .expect("thread");
            assert_eq!(code, pg_error::PG_ERR_WRONG_THREAD as c_int);
            assert_eq!(pg_producer_close(p), 0, "{}", last_error());
            assert_eq!(pg_producer_send(p, &pose(30)), pg_error::PG_ERR_INVALID_ARGUMENT as c_int);
            assert!(last_error().contains("not an open producer"), "{}", last_error());
            assert_eq!(pg_producer_close(p), pg_error::PG_ERR_INVALID_ARGUMENT as c_int);
            assert_eq!(pg_producer_close(std::ptr::null_mut()), 0);
        }
    }
}
