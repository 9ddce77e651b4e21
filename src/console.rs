//! Standard output and error that never panic: a closed pipe (`tandem schema | head`) ends the
//! program quietly with the status a shell gives SIGPIPE, a full disk is an error line. stderr
//! carries progress and notices only, so a line that cannot be written there is dropped.
use std::io::Write;

/// Standard output could not be written.
#[derive(Debug)]
pub struct StdoutError(pub std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "writing to standard output: {}", self.0)
    }
}

impl std::error::Error for StdoutError {}

impl StdoutError {
    pub fn closed(&self) -> bool {
        self.0.kind() == std::io::ErrorKind::BrokenPipe
    }
}

/// Writes one line to stdout, flushed (it is a pipe more often than a terminal).
pub fn out(args: std::fmt::Arguments) -> Result<(), StdoutError> {
    let mut o = std::io::stdout().lock();
    writeln!(o, "{args}").and_then(|_| o.flush()).map_err(StdoutError)
}

/// Writes one line to stderr; one that cannot be written is dropped.
pub fn err(args: std::fmt::Arguments) {
    let _ = writeln!(std::io::stderr().lock(), "{args}");
}

/// `println!` that returns a [`StdoutError`] instead of panicking.
macro_rules! say {
    ($($t:tt)*) => { $crate::console::out(format_args!($($t)*)) };
}

/// `eprintln!` that drops a line stderr cannot take instead of panicking.
macro_rules! note {
    ($($t:tt)*) => { $crate::console::err(format_args!($($t)*)) };
}

pub(crate) use {note, say};
