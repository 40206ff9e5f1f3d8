//! Lines on standard output that end quietly when their reader goes (`plumb report | head`).
//!
//! Why: Rust ignores SIGPIPE, so a write to a closed pipe is an error, and `println!` panics on
//! it. A reader that has what it wants is not a fault: the output ends there, and the command
//! finishes its work (a launcher still stops its nodes, a publish node still writes its
//! summary). Any other write error is told once on stderr, and the output ends too.

use std::io::{ErrorKind, Write};
use std::sync::atomic::{AtomicBool, Ordering};

static ENDED: AtomicBool = AtomicBool::new(false);

/// `println!` that neither panics nor fails: see the module's note.
#[macro_export]
macro_rules! outln {
    () => { $crate::stdout::line(format_args!("")) };
    ($($arg:tt)*) => { $crate::stdout::line(format_args!($($arg)*)) };
}

/// One line on standard output, unless the output has ended.
pub fn line(args: std::fmt::Arguments) {
    if ENDED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")) {
        ENDED.store(true, Ordering::Relaxed);
        if e.kind() != ErrorKind::BrokenPipe {
            eprintln!("standard output: {e}; nothing more is written to it");
        }
    }
}
