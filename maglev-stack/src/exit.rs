//! The supervisor's exit codes, in one place (docs/cli.md, "Exit codes"):
//!
//! | code | [`Exit`] | meaning |
//! | --- | --- | --- |
//! | 0 | | done: the run, report or command succeeded (a run stopped by Ctrl-C, SIGTERM or `ctl stop` too) |
//! | 1 | [`Exit::Refused`] | refused input: a bad rig file, flag value, SPEC or `ctl` word, a design that does not stabilise, a stack that cannot start here, a machine `doctor` finds unfit for real time; and any error not marked otherwise |
//! | 2 | [`Exit::Usage`] | usage: a flag or subcommand the argument parser (clap) does not know, a missing argument |
//! | 3 | [`Exit::Failed`] | the stack failed at run time: a child beyond its restart budget, a lock-step stall, a run that ended with problems, a soak that failed, a tune that did not succeed |
//! | 4 | [`Exit::NoStack`] | no such stack: `ctl`, `monitor`, `stop`, `topic` or `logs` on a name that is not running (or has no log) |
//!
//! A library function marks its error with the code it deserves
//! ([`Exit::error`], [`WithExit::exit`]); the mark survives any
//! `.context(..)` added on top, and `main` reads it back with [`code_of`].
//! An error without a mark exits 1.

use std::fmt;

/// Why the supervisor failed, as its exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Exit {
    /// 1: refused input (the default of every unmarked error).
    Refused,
    /// 2: a usage error (clap's own, which exits by itself).
    Usage,
    /// 3: the stack failed while it ran.
    Failed,
    /// 4: no stack of that name is running.
    NoStack,
}

impl Exit {
    /// Every code, in order.
    pub const ALL: [Exit; 4] = [Exit::Refused, Exit::Usage, Exit::Failed, Exit::NoStack];

    /// The process exit code.
    pub fn code(self) -> i32 {
        match self {
            Exit::Refused => 1,
            Exit::Usage => 2,
            Exit::Failed => 3,
            Exit::NoStack => 4,
        }
    }

    /// What the code means, for `--help` and the docs.
    pub fn meaning(self) -> &'static str {
        match self {
            Exit::Refused => "refused input (bad rig file, value, SPEC, design that does not stabilise)",
            Exit::Usage => "usage error (unknown flag or subcommand, missing argument)",
            Exit::Failed => "the stack failed at run time (restart budget spent, stall, run with problems, failed soak or tune)",
            Exit::NoStack => "no such stack is running (ctl, monitor, stop, logs)",
        }
    }

    /// An error with this code and `message`.
    pub fn error(self, message: impl fmt::Display) -> anyhow::Error {
        self.mark(anyhow::anyhow!("{message}"))
    }

    /// `e` with this code (its message and causes unchanged).
    pub fn mark(self, e: anyhow::Error) -> anyhow::Error {
        anyhow::Error::new(Coded {
            exit: self,
            inner: e,
        })
    }
}

/// The exit-code line of `--help`: "Exit codes: 0 ok, 1 ..., 4 ...".
pub fn help_text() -> String {
    let mut t = String::from("Exit codes:\n  0  ok\n");
    for e in Exit::ALL {
        t += &format!("  {}  {}\n", e.code(), e.meaning());
    }
    t
}

/// An error marked with its exit code. It shows as the error it wraps:
/// the same message, the same causes.
#[derive(Debug)]
pub struct Coded {
    pub exit: Exit,
    inner: anyhow::Error,
}

impl fmt::Display for Coded {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.inner, f)
    }
}

impl std::error::Error for Coded {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.inner.chain().nth(1)
    }
}

/// Marks the error of a result with an exit code.
pub trait WithExit<T> {
    fn exit(self, exit: Exit) -> anyhow::Result<T>;
}

impl<T, E: Into<anyhow::Error>> WithExit<T> for Result<T, E> {
    fn exit(self, exit: Exit) -> anyhow::Result<T> {
        self.map_err(|e| exit.mark(e.into()))
    }
}

/// The mark on `e` (the outermost, if marked twice), else [`Exit::Refused`].
pub fn exit_of(e: &anyhow::Error) -> Exit {
    e.downcast_ref::<Coded>().map_or(Exit::Refused, |c| c.exit)
}

/// The process exit code for `e`.
pub fn code_of(e: &anyhow::Error) -> i32 {
    exit_of(e).code()
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn codes_are_the_documented_ones() {
        let codes: Vec<i32> = Exit::ALL.iter().map(|e| e.code()).collect();
        assert_eq!(codes, [1, 2, 3, 4]);
        let help = help_text();
        for n in 0..=4 {
            assert!(help.contains(&format!("  {n}  ")), "{help}");
        }
    }

    #[test]
    fn an_unmarked_error_is_a_refusal() {
        assert_eq!(code_of(&anyhow::anyhow!("bad value")), 1);
    }

    #[test]
    fn the_mark_survives_context_and_keeps_the_message() {
        let e = Exit::NoStack.error("no stack named 'x' is running");
        assert_eq!(code_of(&e), 4);
        assert_eq!(e.to_string(), "no stack named 'x' is running");
        let e = Err::<(), _>(e).context("stopping 'x'").unwrap_err();
        assert_eq!(code_of(&e), 4);
        assert_eq!(
            format!("{e:#}"),
            "stopping 'x': no stack named 'x' is running"
        );
    }

    #[test]
    fn a_marked_cause_chain_reads_as_before() {
        let cause: anyhow::Result<()> = Err(anyhow::anyhow!("plant-proc ended"));
        let e = cause.context("the run").exit(Exit::Failed).unwrap_err();
        assert_eq!(code_of(&e), 3);
        assert_eq!(format!("{e:#}"), "the run: plant-proc ended");
        assert_eq!(e.chain().count(), 2);
        // The outermost mark wins.
        let e = Err::<(), _>(e).exit(Exit::Refused).unwrap_err();
        assert_eq!(exit_of(&e), Exit::Refused);
    }

    #[test]
    fn io_errors_take_a_mark_too() {
        let r: Result<(), std::io::Error> = Err(std::io::Error::other("gone"));
        let e = r.exit(Exit::NoStack).unwrap_err();
        assert_eq!((code_of(&e), e.to_string()), (4, "gone".to_string()));
    }
}
