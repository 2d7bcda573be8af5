//! The command line: [`Cli`], and one file per subcommand, each its flags
//! (a `clap::Args` struct) and what it does with them.

pub mod bridge;
pub mod clean;
pub mod completions;
pub mod contract;
pub mod ctl;
pub mod design;
pub mod doctor;
pub mod export;
pub mod hop_probe;
pub mod latency;
pub mod list;
pub mod logs;
pub mod man;
pub mod monitor;
pub mod record;
pub mod rig;
pub mod run;
pub mod soak;
pub mod stop;
pub mod sweep;
pub mod topic;
pub mod tune;

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "supervisor",
    version = crate::VERSION,
    about = "Runs, designs and cleans up maglev rig stacks",
    after_help = maglev_stack::exit::help_text()
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Cmd>,
    /// More diagnostics on stderr: -v debug, -vv trace (default: info, or
    /// RUST_LOG when set).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Warnings and errors only on stderr: no progress, no status line.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
}

#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// Start the plant, sensor and controller processes and run the rig.
    Run(run::RunCmd),
    /// Serve a running stack until it ends: its telemetry to Foxglove
    /// (WebSocket, read-only), and to remote clients over Zenoh.
    Bridge(bridge::BridgeCmd),
    /// Record a remote stack's telemetry (at its bridge's rate), events and
    /// latency summaries, until --duration, Ctrl-C, or the stack ends.
    Record(record::RecordCmd),
    /// Check what this machine offers the real-time loops (SCHED_FIFO,
    /// locked memory, cores, governor, kernel, hypervisor, /dev/shm,
    /// cyclictest) and say what to change; exit 1 if real time cannot be had.
    Doctor(doctor::DoctorCmd),
    /// Measure every loop and hop in real time against the 5 kHz and 500 Hz
    /// budgets, then cyclictest and a raw iceoryx2 hop on the same cores.
    Latency(latency::LatencyCmd),
    /// Send a command to a running stack: status | setpoint 5.5mm | force 2N |
    /// stop | restart control-proc.
    Ctl(ctl::CtlCmd),
    /// The stacks running here: name, rig, clock, command, supervisor
    /// pid and uptime.
    List(list::ListCmd),
    /// Print the log of a stack started with `run --daemon`
    /// (/tmp/maglev/STACK.log).
    Logs(logs::LogsCmd),
    /// Stop a running stack (`ctl stop`) and wait until its supervisor is gone.
    Stop(stop::StopCmd),
    /// Attach to a running stack: a terminal UI, or JSON lines with --json.
    Monitor(monitor::MonitorCmd),
    /// A running stack's topics (`topic list`), and how often one is
    /// published (`topic hz TOPIC`).
    Topic(topic::TopicCmd),
    /// Auto-tune a rig from a cold start by its kind's tuner, in the stages
    /// that tuner has (`--rig` defaults to the first rig that tunes).
    Tune(tune::TuneCmd),
    /// Convert an MCAP recording back to the CSV and events file that
    /// `--record FILE.csv` writes for the same run.
    Export(export::ExportCmd),
    /// Print the design of a rig from its rig file, by the method of its
    /// kind's source (docs/rigs.md names each), with that kind's own flags.
    Design(design::DesignCmd),
    /// Run a stack in real time and SIGKILL a random child every few
    /// seconds (seeded): report how long each recovery took, whether the
    /// supervisor killed a healthy child, face hits and files left. Fails
    /// unless every kill recovered, nobody was blamed wrongly, no face was
    /// touched and nothing was left (exit 3).
    Soak(soak::SoakCmd),
    /// Run a rig file over a grid or a seeded random set of values at any
    /// of its TOML paths, each case with the sim clock, in parallel, and
    /// write one summary row per case (overshoot, settling, peak error,
    /// touch-downs, stable or not).
    Sweep(sweep::SweepCmd),
    /// Remove what a stack left in /dev/shm and its root path.
    Clean(clean::CleanCmd),
    /// Print a shell completion script: `supervisor completions bash >
    /// ~/.local/share/bash-completion/completions/supervisor`.
    Completions(completions::CompletionsCmd),
    /// The contract a controller of one's own keeps with a rig's stack:
    /// services, payload layouts, type names and rules, generated from the
    /// Rust types.
    Contract(contract::ContractCmd),
    /// The rigs: which are built in, and what a controller of one reads
    /// and writes.
    Rig(rig::RigCmd),
    /// Write the man pages (roff): supervisor.1 and supervisor-COMMAND.1
    /// for each subcommand into DIR; without --out, supervisor.1 to stdout.
    Man(man::ManCmd),
    /// One end of the raw iceoryx2 hop baseline (started by the supervisor).
    #[command(hide = true)]
    HopProbe(hop_probe::HopProbeCmd),
}

impl Cli {
    /// Runs the subcommand; none is `supervisor run` with every default.
    pub fn dispatch(self) -> anyhow::Result<()> {
        let cmd = match self.command {
            Some(c) => c,
            None => Cli::parse_from(["supervisor", "run"])
                .command
                .context("the default command")?,
        };
        match cmd {
            Cmd::Run(c) => c.run(),
            Cmd::Bridge(c) => c.run(),
            Cmd::Record(c) => c.run(),
            Cmd::Latency(c) => c.run(),
            Cmd::Doctor(c) => c.run(),
            Cmd::Topic(c) => c.run(),
            Cmd::Ctl(c) => c.run(),
            Cmd::List(c) => c.run(),
            Cmd::Logs(c) => c.run(),
            Cmd::Stop(c) => c.run(),
            Cmd::Monitor(c) => c.run(),
            Cmd::Tune(c) => c.run(),
            Cmd::Export(c) => c.run(),
            Cmd::Design(c) => c.run(),
            Cmd::Soak(c) => c.run(),
            Cmd::Sweep(c) => c.run(),
            Cmd::Clean(c) => c.run(),
            Cmd::Completions(c) => c.run(),
            Cmd::Contract(c) => c.run(),
            Cmd::Rig(c) => c.run(),
            Cmd::Man(c) => c.run(),
            Cmd::HopProbe(c) => c.run(),
        }
    }
}

/// Serving a stack over Zenoh (`run` and `bridge`).
#[derive(Debug, Clone, clap::Args)]
pub struct ZenohServe {
    /// Serve the stack to remote clients over Zenoh, listening on
    /// ENDPOINT (default tcp/127.0.0.1:7447, loopback only; tcp/0.0.0.0:7447:
    /// every interface); repeatable.
    #[arg(long, value_name = "ENDPOINT", num_args = 0..=1, default_missing_value = crate::remote::DEFAULT_LISTEN, action = clap::ArgAction::Append)]
    zenoh_listen: Vec<String>,
    /// Serve over Zenoh with this full Zenoh config (JSON5) instead.
    #[arg(long, value_name = "CONFIG", conflicts_with = "zenoh_listen")]
    zenoh: Option<PathBuf>,
    /// Let remote clients send commands (setpoint, force, stop, restart);
    /// without it only `status` is answered.
    #[arg(long)]
    allow_control: bool,
    /// At most this many telemetry samples a second go out (newest win).
    #[arg(long, value_name = "HZ", default_value_t = crate::bridge::zenoh::DEFAULT_RATE_HZ, allow_hyphen_values = true)]
    zenoh_rate: f64,
}

impl ZenohServe {
    /// The bridge's Zenoh transport, when one was asked for.
    fn args(&self) -> anyhow::Result<Option<crate::bridge::ZenohArgs>> {
        use crate::remote::{check_endpoint, SessionConfig};
        let config = match (&self.zenoh, self.zenoh_listen.is_empty()) {
            (Some(p), _) => SessionConfig::File(p.clone()),
            (None, false) => SessionConfig::Listen(
                self.zenoh_listen
                    .iter()
                    .map(|e| check_endpoint("--zenoh-listen", e))
                    .collect::<anyhow::Result<_>>()?,
            ),
            (None, true) => {
                if self.allow_control {
                    anyhow::bail!("--allow-control: it is for commands over Zenoh; give --zenoh-listen [ENDPOINT] too");
                }
                return Ok(None);
            }
        };
        // The same check the bridge makes, before a stack starts.
        crate::bridge::zenoh::check_rate(self.zenoh_rate)?;
        if let SessionConfig::File(_) = &config {
            config.build()?;
        }
        Ok(Some(crate::bridge::ZenohArgs {
            config,
            allow_control: self.allow_control,
            rate_hz: self.zenoh_rate,
        }))
    }
}

/// A stack on another machine, through the bridge at these endpoints.
#[derive(Debug, Clone, clap::Args)]
pub struct Connect {
    /// Reach the stack over Zenoh through the bridge at ENDPOINT
    /// (tcp/HOST:PORT) instead of here; repeatable. --name may then be
    /// HOST/STACK.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
}

/// Writes `text` to `path`, or to stdout for `-`.
fn write_out(path: &std::path::Path, text: &str) -> anyhow::Result<()> {
    if path.as_os_str() == "-" {
        maglev_stack::output::print(text)
    } else {
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
    }
}

/// Writes `v` as pretty JSON to `path` (`--json-out`).
fn write_json(path: &std::path::Path, v: &serde_json::Value) -> anyhow::Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(v)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))
}
