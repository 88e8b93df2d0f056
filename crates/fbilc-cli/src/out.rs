//! All terminal output goes through here, so a closed pipe or a full
//! device on stdout or stderr is the reader's business, never a panic.
//!
//! `println!` panics when stdout is gone (`fbilc status | head -c0`). The
//! macros [`say!`](crate::say) and [`warn!`](crate::warn) write instead and
//! remember the first stdout failure; [`stdout_error`] then decides: a broken
//! pipe means the reader left and is not an error; any other failure is an
//! error (exit 1) unless the command had already committed its work (a
//! `learn` whose state is saved exits 0, so a retrying rig script never
//! applies the same trial twice).

use std::io::{ErrorKind, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

static STDOUT_FAILURE: Mutex<Option<(ErrorKind, String)>> = Mutex::new(None);
static COMMITTED: AtomicBool = AtomicBool::new(false);

/// What a line shows on a terminal: its control and invisible formatting
/// characters (an ESC, a BEL, a NUL or a bidi override in a path the user
/// typed) as `\u{XXXX}`, its line breaks kept. Labels from a config never
/// hold them ([`fbilc_config::text`]); paths and quoted input can.
fn terminal_safe(args: std::fmt::Arguments<'_>) -> String {
    fbilc_config::text::escape_keeping_lines(&args.to_string())
}

/// Writes one line to stdout; after the first failure, writes nothing more.
pub fn line(args: std::fmt::Arguments<'_>) {
    let mut failure = STDOUT_FAILURE.lock().unwrap_or_else(|p| p.into_inner());
    if failure.is_some() {
        return;
    }
    let text = terminal_safe(args);
    let mut out = std::io::stdout().lock();
    if let Err(e) = out
        .write_all(text.as_bytes())
        .and_then(|_| out.write_all(b"\n"))
        .and_then(|_| out.flush())
    {
        *failure = Some((e.kind(), e.to_string()));
    }
}

/// Writes one line to stderr, ignoring any failure (there is nowhere left
/// to report it).
pub fn warn_line(args: std::fmt::Arguments<'_>) {
    let text = terminal_safe(args);
    let mut err = std::io::stderr().lock();
    let _ = err
        .write_all(text.as_bytes())
        .and_then(|_| err.write_all(b"\n"));
}

/// Marks the command's work as done (its files are written): from here on
/// a failure to print its summary does not change the exit code.
pub fn commit() {
    COMMITTED.store(true, Ordering::SeqCst);
}

/// The error to report for stdout, if any (see the module docs).
pub fn stdout_error() -> Option<String> {
    let failure = STDOUT_FAILURE.lock().unwrap_or_else(|p| p.into_inner());
    match &*failure {
        None => None,
        Some((ErrorKind::BrokenPipe, _)) => None,
        Some(_) if COMMITTED.load(Ordering::SeqCst) => None,
        Some((_, msg)) => Some(format!("cannot write to standard output: {msg}")),
    }
}

/// `println!` that never panics.
#[macro_export]
macro_rules! say {
    () => { $crate::out::line(format_args!("")) };
    ($($t:tt)*) => { $crate::out::line(format_args!($($t)*)) };
}

/// `eprintln!` that never panics.
#[macro_export]
macro_rules! warn {
    ($($t:tt)*) => { $crate::out::warn_line(format_args!($($t)*)) };
}
