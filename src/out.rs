//! Standard output as Unix tools treat it: a reader that went away (`posegauge eval … | head`)
//! ends the program quietly with status 0, with no panic and no error line. Also the lines every
//! command writes the same way: the files it wrote, its warnings.

use std::io::Write as _;

/// Writes `text` to stdout; a closed pipe ends the program (status 0) without a word.
pub fn print(text: &str) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => quiet_exit(),
        other => other,
    }
}

/// `wrote PATH` for each file written, through [`print()`].
pub fn wrote(paths: &[std::path::PathBuf]) -> std::io::Result<()> {
    paths.iter().try_for_each(|path| print(&format!("wrote {}\n", path.display())))
}

/// A warning on stderr.
pub fn warn(message: impl std::fmt::Display) {
    eprintln!("posegauge: warning: {message}");
}

/// Whether `error` (or anything in its chain) is a write to a closed pipe.
pub fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error
        .chain()
        .any(|e| e.downcast_ref::<std::io::Error>().is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe))
}

/// Ends the program as a Unix tool does when its reader has gone: nothing more to say.
pub fn quiet_exit() -> ! {
    std::process::exit(0)
}

/// `println!` through [`print()`]: `outln!(…)?` returns the write's error instead of panicking.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::out::print(&format!("{}\n", format_args!($($arg)*)))
    };
}
pub(crate) use outln;
