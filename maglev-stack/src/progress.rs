//! Progress of long work on stderr, for a person at a terminal: a bar or a
//! spinner with what is being done and the time it has taken, one line
//! rewritten in place. Nothing is drawn when stderr is not a terminal
//! (tests, pipes, the daemon's log) or under `-q`; there a step's text is
//! a log line instead ([`Progress::step`]), as it was before there was a
//! bar.
//!
//! One bar is shown at a time. Work started while another's bar is shown
//! (a design inside `design --compare`, the run inside `latency`) writes
//! into that bar's message instead of drawing its own. Log lines
//! ([`crate::log`]) are written around the bar ([`suspend`]), so neither
//! breaks the other.

use indicatif::{ProgressBar, ProgressStyle};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Duration;

/// The bar shown now, if any.
static SHOWN: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Set by `-q`: no bar, no status line.
static QUIET: AtomicBool = AtomicBool::new(false);

/// How often a spinner and its elapsed time are redrawn while the work
/// itself reports nothing.
const TICK: Duration = Duration::from_millis(200);

/// Turns every bar off (`-q`).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Whether a bar would be drawn: stderr is a terminal and `-q` not given.
pub fn visible() -> bool {
    !QUIET.load(Ordering::Relaxed) && std::io::IsTerminal::is_terminal(&std::io::stderr())
}

thread_local! {
    /// This thread is inside [`suspend`]: the bar is cleared already (and
    /// suspending it again would wait on its own lock).
    static SUSPENDED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` (which writes to the terminal) with the shown bar, if any,
/// cleared first and drawn again after. Never call it in a real-time
/// loop: it waits for the bar's lock.
pub fn suspend<T>(f: impl FnOnce() -> T) -> T {
    if SUSPENDED.with(|s| s.get()) {
        return f();
    }
    let bar = SHOWN.lock().ok().and_then(|s| s.clone());
    match bar {
        Some(b) => b.suspend(|| {
            SUSPENDED.with(|s| s.set(true));
            let out = f();
            SUSPENDED.with(|s| s.set(false));
            out
        }),
        None => f(),
    }
}

/// One piece of long work's progress. Dropping it removes its bar.
pub struct Progress {
    bar: ProgressBar,
    /// It drew its own bar (else it writes into another's, or nowhere).
    owner: bool,
    /// The other bar's message when this began writing into it.
    base: Option<String>,
}

impl Progress {
    /// `len` like steps of `what` (e.g. "cases"), with the time taken and
    /// the time to go.
    pub fn bar(len: u64, what: &str) -> Progress {
        Self::start(
            len,
            &format!("{{bar:40}} {{pos}}/{{len}} {what}, {{elapsed}} elapsed, about {{eta}} to go"),
            false,
        )
    }

    /// `len` steps whose lengths differ widely (designs, stages, phases):
    /// no time-to-go guess, the elapsed time kept moving.
    pub fn steps(len: u64, what: &str) -> Progress {
        Self::start(
            len,
            &format!("{{spinner}} {{pos}}/{{len}} {what}, {{elapsed}}: {{wide_msg}}"),
            true,
        )
    }

    /// Work of unknown length: a spinner, the elapsed time and a message.
    pub fn spinner() -> Progress {
        Self::start(0, "{spinner} {elapsed}: {wide_msg}", true)
    }

    /// One line of text rewritten in place (`run`'s status line).
    pub fn line() -> Progress {
        Self::start(0, "{wide_msg}", false)
    }

    fn start(len: u64, template: &str, tick: bool) -> Progress {
        let Ok(mut shown) = SHOWN.lock() else {
            return Self::hidden();
        };
        if let Some(other) = shown.as_ref() {
            return Progress {
                bar: other.clone(),
                owner: false,
                base: Some(other.message()),
            };
        }
        if !visible() {
            return Self::hidden();
        }
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        if tick {
            bar.enable_steady_tick(TICK);
        }
        *shown = Some(bar.clone());
        Progress {
            bar,
            owner: true,
            base: None,
        }
    }

    /// Nothing drawn, whatever stderr is.
    pub fn hidden() -> Progress {
        Progress {
            bar: ProgressBar::hidden(),
            owner: false,
            base: None,
        }
    }

    /// Whether anything of it is drawn.
    pub fn is_visible(&self) -> bool {
        !self.bar.is_hidden()
    }

    /// What is being done now.
    pub fn message(&self, text: &str) {
        match &self.base {
            Some(b) if !b.is_empty() => self.bar.set_message(format!("{b}: {text}")),
            _ => self.bar.set_message(text.to_string()),
        }
    }

    /// The next step begins, saying `text`: on the bar when it is drawn;
    /// otherwise a log line, as a step of long work says without one.
    pub fn step(&self, text: &str) {
        if self.is_visible() {
            self.message(text);
        } else {
            tracing::info!("{text}");
        }
    }

    /// One step done.
    pub fn inc(&self) {
        if self.owner {
            self.bar.inc(1);
        }
    }

    /// Runs `f` (which writes to the terminal) around the bar.
    pub fn suspend<T>(&self, f: impl FnOnce() -> T) -> T {
        suspend(f)
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if self.owner {
            self.bar.finish_and_clear();
            if let Ok(mut shown) = SHOWN.lock() {
                *shown = None;
            }
        } else if let Some(b) = self.base.take() {
            self.bar.set_message(b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_is_drawn_without_a_terminal_and_steps_still_count() {
        // `cargo test` captures stderr into a pipe: no terminal.
        if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
            return;
        }
        let p = Progress::steps(3, "designs");
        assert!(!p.is_visible());
        p.step("the first");
        p.inc();
        // A bar that is not drawn is not one that others write into.
        assert!(SHOWN.lock().unwrap().is_none());
        assert_eq!(suspend(|| 7), 7);
    }
}
