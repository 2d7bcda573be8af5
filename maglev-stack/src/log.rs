//! The supervisor's diagnostics: `tracing` events written to stderr as
//! one line each, `supervisor: message`, with `warning: `, `error: `,
//! `debug: ` or `trace: ` after the colon for those levels. The level is
//! `info` by default, `-v` debug, `-vv` trace, `-q` warnings and errors
//! only; without `-v`/`-q`, `RUST_LOG` (an `EnvFilter` directive such as
//! `debug` or `maglev_stack=trace`) sets it when it is set.
//!
//! A line is written around the progress bar or status line on the
//! terminal ([`crate::progress::suspend`]); a closed or full stderr drops
//! it rather than failing the command. Nothing that runs in a real-time
//! loop logs: `run` hands its events to a thread of its own
//! ([`crate::status`]).

use std::fmt;
use std::io::Write;
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::fmt::format::{FormatEvent, FormatFields, Writer};
use tracing_subscriber::fmt::{FmtContext, MakeWriter};
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::EnvFilter;

/// The filter directive of `-v` counted and `-q`: `None` when neither
/// is given (then `RUST_LOG`, else `info`).
pub fn level(verbose: u8, quiet: bool) -> Option<&'static str> {
    match (verbose, quiet) {
        (_, true) => Some("warn"),
        (0, false) => None,
        (1, false) => Some("debug"),
        (_, false) => Some("trace"),
    }
}

/// Zenoh's own messages (sessions opened and closed, every link) are for
/// whoever debugs Zenoh (its warnings too: "scouting delay elapsed" on
/// every client): errors only, unless `RUST_LOG` asks for more.
const ZENOH: &str = "zenoh=error";

/// The filter in force: the flags', else a valid `RUST_LOG`, else `info`.
fn filter(verbose: u8, quiet: bool) -> EnvFilter {
    match level(verbose, quiet) {
        Some(l) => EnvFilter::new(format!("{l},{ZENOH}")),
        None => EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| EnvFilter::new(format!("info,{ZENOH}"))),
    }
}

/// Sets the process's subscriber (once; a second call changes nothing),
/// quiets iceoryx2's own warnings ([`maglev_bus::quiet_iceoryx2`]) and,
/// with `-q`, turns the progress bars and the status line off.
pub fn init(verbose: u8, quiet: bool) {
    maglev_bus::quiet_iceoryx2();
    crate::progress::set_quiet(quiet);
    let _ = tracing::subscriber::set_global_default(subscriber(filter(verbose, quiet), Stderr));
}

/// The subscriber [`init`] sets, writing to `writer`.
pub fn subscriber<W>(filter: EnvFilter, writer: W) -> impl Subscriber + Send + Sync
where
    W: for<'a> MakeWriter<'a> + Send + Sync + 'static,
{
    // Plain text whatever features another crate turns on (zenoh's
    // tracing-subscriber has `ansi`): the lines go to logs and pipes too.
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .with_ansi(false)
        .event_format(Line)
        .finish()
}

/// `supervisor: [level: ]message field=value ...`.
struct Line;

impl<S, N> FormatEvent<S, N> for Line
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut w: Writer<'_>,
        event: &Event<'_>,
    ) -> fmt::Result {
        let level = match *event.metadata().level() {
            Level::ERROR => "error: ",
            Level::WARN => "warning: ",
            Level::INFO => "",
            Level::DEBUG => "debug: ",
            Level::TRACE => "trace: ",
        };
        write!(w, "supervisor: {level}")?;
        ctx.field_format().format_fields(w.by_ref(), event)?;
        writeln!(w)
    }
}

/// stderr, around the progress bar; what cannot be written is dropped.
struct Stderr;

impl Write for Stderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        crate::progress::suspend(|| {
            let mut e = std::io::stderr().lock();
            let _ = e.write_all(buf).and_then(|()| e.flush());
        });
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl<'a> MakeWriter<'a> for Stderr {
    type Writer = Stderr;
    fn make_writer(&'a self) -> Stderr {
        Stderr
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// Collects what the subscriber writes.
    #[derive(Clone, Default)]
    struct Captured(Arc<Mutex<Vec<u8>>>);

    impl Write for Captured {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl<'a> MakeWriter<'a> for Captured {
        type Writer = Captured;
        fn make_writer(&'a self) -> Captured {
            self.clone()
        }
    }

    fn logged(verbose: u8, quiet: bool) -> String {
        let out = Captured::default();
        let filter = EnvFilter::new(level(verbose, quiet).unwrap_or("info"));
        tracing::subscriber::with_default(subscriber(filter, out.clone()), || {
            tracing::error!("no stack named x");
            tracing::warn!("this stack shares cores");
            tracing::info!("stack 'x', rig 'suspension'");
            tracing::debug!(tick = 3, "drive sent");
            tracing::trace!("a sample");
        });
        let text = out.0.lock().unwrap().clone();
        String::from_utf8(text).unwrap()
    }

    #[test]
    fn lines_read_as_before_and_the_flags_set_the_level() {
        assert_eq!(
            logged(0, false),
            "supervisor: error: no stack named x\n\
             supervisor: warning: this stack shares cores\n\
             supervisor: stack 'x', rig 'suspension'\n"
        );
        assert_eq!(
            logged(0, true),
            "supervisor: error: no stack named x\nsupervisor: warning: this stack shares cores\n"
        );
        let debug = logged(1, false);
        assert!(
            debug.ends_with("supervisor: debug: drive sent tick=3\n"),
            "{debug}"
        );
        assert!(logged(2, false).ends_with("supervisor: trace: a sample\n"));
    }
}
