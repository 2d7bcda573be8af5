//! supervisor: starts, drives and records a stack; reports its design.

use anyhow::Context;
use clap::{CommandFactory, Parser, Subcommand};
use maglev::rigs::registry::AnyRig;
use maglev::rigs::registry::RigVisitor;
use maglev::rigs::{DesignReport, Rig};
use maglev_bus::{RtMode, StackName, Trigger};
use maglev_stack::exit::Exit;
use maglev_stack::{launch, run, DEFAULT_STACK};
use std::path::PathBuf;
use supervisor::latency;

#[derive(Debug, Parser)]
#[command(
    name = "supervisor",
    version = supervisor::VERSION,
    about = "Runs, designs and cleans up maglev rig stacks",
    after_help = maglev_stack::exit::help_text()
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
    /// More diagnostics on stderr: -v debug, -vv trace (default: info, or
    /// RUST_LOG when set).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Warnings and errors only on stderr: no progress, no status line.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
}

/// Serving a stack over Zenoh (`run` and `bridge`).
#[derive(Debug, Clone, clap::Args)]
struct ZenohServe {
    /// Serve the stack to remote clients over Zenoh, listening on
    /// ENDPOINT (default tcp/127.0.0.1:7447, loopback only; tcp/0.0.0.0:7447:
    /// every interface); repeatable.
    #[arg(long, value_name = "ENDPOINT", num_args = 0..=1, default_missing_value = supervisor::remote::DEFAULT_LISTEN, action = clap::ArgAction::Append)]
    zenoh_listen: Vec<String>,
    /// Serve over Zenoh with this full Zenoh config (JSON5) instead.
    #[arg(long, value_name = "CONFIG", conflicts_with = "zenoh_listen")]
    zenoh: Option<PathBuf>,
    /// Let remote clients send commands (setpoint, force, stop, restart);
    /// without it only `status` is answered.
    #[arg(long)]
    allow_control: bool,
    /// At most this many telemetry samples a second go out (newest win).
    #[arg(long, value_name = "HZ", default_value_t = supervisor::bridge::zenoh::DEFAULT_RATE_HZ, allow_hyphen_values = true)]
    zenoh_rate: f64,
}

impl ZenohServe {
    /// The bridge's Zenoh transport, when one was asked for.
    fn args(&self) -> anyhow::Result<Option<supervisor::bridge::ZenohArgs>> {
        use supervisor::remote::{check_endpoint, SessionConfig};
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
        supervisor::bridge::zenoh::check_rate(self.zenoh_rate)?;
        if let SessionConfig::File(_) = &config {
            config.build()?;
        }
        Ok(Some(supervisor::bridge::ZenohArgs {
            config,
            allow_control: self.allow_control,
            rate_hz: self.zenoh_rate,
        }))
    }
}

/// A stack on another machine, through the bridge at these endpoints.
#[derive(Debug, Clone, clap::Args)]
struct Connect {
    /// Reach the stack over Zenoh through the bridge at ENDPOINT
    /// (tcp/HOST:PORT) instead of here; repeatable. --name may then be
    /// HOST/STACK.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
}

#[derive(Debug, Subcommand)]
enum RigCmd {
    /// The built-in rigs, by name and kind.
    List {
        /// One JSON object per line: name, kind.
        #[arg(long)]
        json: bool,
    },
    /// A rig's controller interface: the measurements a controller reads
    /// and the commands it writes (unit, range, value at the operating
    /// point), its rate, and the reference it gets.
    Show {
        /// Built-in rig name or path to a rig file.
        rig: String,
        /// One JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Check a controller file against a rig as `run --controller` does,
    /// and print its closed loops with the rig's linearised plant.
    Check {
        /// Built-in rig name or path to a rig file.
        rig: String,
        /// The controller file.
        controller: String,
        /// One JSON object instead of the text.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Start the plant, sensor and controller processes and run the rig.
    Run {
        /// Built-in rig name or path to a rig file.
        #[arg(long, default_value = "suspension")]
        rig: String,
        /// Stack name: its shared-memory files never meet another stack's.
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        /// realtime: four processes on deadlines; lockstep: four processes,
        /// one tick at a time; sim: one process, the same recording as
        /// lockstep, no monitor or ctl.
        #[arg(long, value_enum, default_value_t = maglev_stack::clock::RunClock::Realtime)]
        clock: maglev_stack::clock::RunClock,
        /// Seconds of simulated time; default: until Ctrl-C or SIGTERM.
        #[arg(long, allow_hyphen_values = true)]
        duration: Option<f64>,
        /// Gap reference SPEC: const:6mm, step:6mm:5.5mm@2s,
        /// square:6mm:0.75mm:1Hz, sine:6mm:0.1mm:2Hz. Default: the rig's
        /// nominal gap.
        #[arg(long)]
        reference: Option<String>,
        /// Downward force SPEC, in newtons: const:2N, step:0N:2.5N@2s, ...
        #[arg(long)]
        force: Option<String>,
        /// Record the run: FILE.csv (one row per sensor sample, events
        /// beside) or FILE.mcap (a channel per topic, for Foxglove).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Sensor noise seed (default: the rig file's).
        #[arg(long)]
        seed: Option<u64>,
        /// Real-time setup of the children: off, warn or strict.
        #[arg(long, default_value = "warn")]
        rt: RtMode,
        /// How control-proc is woken in real time.
        #[arg(long, value_enum, default_value_t = Trigger::Event)]
        trigger: Trigger,
        /// Detach: run in the background (log in /tmp/maglev-STACK.log).
        #[arg(long)]
        daemon: bool,
        /// Write the supervisor's pid here while it runs (default with
        /// --daemon: /tmp/maglev-STACK.pid); removed when it ends.
        #[arg(long)]
        pid_file: Option<PathBuf>,
        /// Cores for the children in real time: the plant on the first,
        /// sensor and controller on the second (default: the rig file's).
        #[arg(long, allow_hyphen_values = true)]
        cores: Option<String>,
        /// SCHED_FIFO priority of the children in real time (default: the
        /// rig file's, else 80; none with --rt off).
        #[arg(long, allow_hyphen_values = true)]
        priority: Option<i32>,
        /// The controller file control-proc runs (`supervisor design
        /// --rig R --out FILE`, or one of your own: docs/controllers.md),
        /// or the push-pull axis's gains file (also as --gains); default:
        /// the rig's built-in controller.
        #[arg(long, visible_alias = "gains")]
        controller: Option<String>,
        /// A controller of one's own, in any language: the shell command
        /// the supervisor starts in control-proc's place, with the stack
        /// in its environment (`supervisor contract`); lock-step and real
        /// time.
        #[arg(long, value_name = "COMMAND")]
        controller_cmd: Option<String>,
        /// Set a number of the rig file for this run: its dotted TOML path
        /// and a value in its SI unit (`--set magnet.mass_kg=5.5`);
        /// repeatable, checked as the rig file is.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// Serve the telemetry to Foxglove at HOST:PORT (default
        /// 127.0.0.1:8765, loopback only): a `supervisor bridge` beside the stack.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = supervisor::bridge::DEFAULT_FOXGLOVE)]
        foxglove: Option<String>,
        #[command(flatten)]
        zenoh: ZenohServe,
        /// Print the final summary as one JSON object (with --daemon: the
        /// detached supervisor's pid and files).
        #[arg(long)]
        json: bool,
    },
    /// Serve a running stack until it ends: its telemetry to Foxglove
    /// (WebSocket, read-only), and to remote clients over Zenoh.
    Bridge {
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        /// Serve Foxglove at HOST:PORT (0.0.0.0:8765: every interface; port
        /// 0: a free one, printed). The default without --zenoh-listen or
        /// --zenoh: 127.0.0.1:8765.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = supervisor::bridge::DEFAULT_FOXGLOVE)]
        foxglove: Option<String>,
        #[command(flatten)]
        zenoh: ZenohServe,
    },
    /// Record a remote stack's telemetry (at its bridge's rate), events and
    /// latency summaries, until --duration, Ctrl-C, or the stack ends.
    Record {
        #[command(flatten)]
        connect: Connect,
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        /// FILE.csv or FILE.mcap.
        #[arg(long)]
        out: PathBuf,
        /// Seconds to record (default: until Ctrl-C or the stack ends).
        #[arg(long, allow_hyphen_values = true)]
        duration: Option<f64>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Measure every loop and hop in real time against the 5 kHz and 500 Hz
    /// budgets, then cyclictest and a raw iceoryx2 hop on the same cores.
    Latency {
        #[arg(long, default_value = "suspension")]
        rig: String,
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        /// Seconds for the stack, and again for each baseline.
        #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
        duration: f64,
        /// Load the measured cores with stress-ng while measuring.
        #[arg(long, value_enum, default_value_t = latency::Load::None)]
        load: latency::Load,
        /// The cores to run on: the plant on the first, sensor and controller
        /// on the second (default: the rig file's, else all).
        #[arg(long, allow_hyphen_values = true)]
        cores: Option<String>,
        /// How control-proc is woken.
        #[arg(long, value_enum, default_value_t = Trigger::Event)]
        trigger: Trigger,
        /// Real-time setup: off, warn (say what failed, go on) or strict (refuse).
        #[arg(long, default_value = "warn")]
        rt: RtMode,
        /// SCHED_FIFO priority of the loops and of the baselines (default:
        /// the rig file's, else 80).
        #[arg(long, allow_hyphen_values = true)]
        priority: Option<i32>,
        /// Print the report as one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Write the report as one JSON object to FILE.
        #[arg(long, value_name = "FILE")]
        json_out: Option<PathBuf>,
        /// Write the distributions in cyclictest's histogram format.
        #[arg(long)]
        histogram: Option<PathBuf>,
        /// Draw the distributions (log scale, budgets marked) as a PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// The controller file control-proc runs (as `run --controller`).
        #[arg(long, visible_alias = "gains")]
        controller: Option<String>,
        /// A controller of one's own in control-proc's place (as `run
        /// --controller-cmd`).
        #[arg(long, value_name = "COMMAND")]
        controller_cmd: Option<String>,
        /// Record the stack's run: FILE.csv or FILE.mcap (with /latency).
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// Send a command to a running stack: status | setpoint 5.5mm | force 2N |
    /// stop | restart control-proc.
    Ctl {
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        #[command(flatten)]
        connect: Connect,
        /// The answer as one JSON object (`status --json` is the same).
        #[arg(long)]
        json: bool,
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        words: Vec<String>,
    },
    /// The stacks running here: name, rig, clock, command, supervisor
    /// pid and uptime.
    List {
        #[command(flatten)]
        connect: Connect,
        /// One JSON object: `stacks`, and `stale` info files left by a
        /// supervisor that no longer runs.
        #[arg(long)]
        json: bool,
    },
    /// Print the log of a stack started with `run --daemon`
    /// (/tmp/maglev-STACK.log).
    Logs {
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        /// Keep printing what it adds until the stack ends (or Ctrl-C).
        #[arg(long, short = 'f')]
        follow: bool,
    },
    /// Stop a running stack (`ctl stop`) and wait until its supervisor is gone.
    Stop {
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        /// Seconds to wait for it to end.
        #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
        timeout: f64,
    },
    /// Attach to a running stack: a terminal UI, or JSON lines with --json.
    Monitor {
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        #[command(flatten)]
        connect: Connect,
        /// One JSON object per telemetry sample on stdout, for scripts.
        #[arg(long)]
        json: bool,
        /// Stop after this many seconds (--json).
        #[arg(long, allow_hyphen_values = true)]
        duration: Option<f64>,
        /// Keys change the setpoint (up/down) and the force (left/right, 0).
        #[arg(long)]
        control: bool,
    },
    /// Auto-tune the push-pull rig from a cold start (seed 001): sensor
    /// calibration, relay identification, levitation, bias adjustment, PD tuning.
    Tune {
        #[arg(long, default_value = "pushpull")]
        rig: String,
        /// Stack name (for --clock realtime).
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: supervisor::tune::Clock,
        /// Damping ratio of the reference model.
        #[arg(long, default_value_t = 0.5, allow_hyphen_values = true)]
        zeta: f64,
        /// Natural frequency of the reference model, in units of the identified wn0.
        #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
        wn_star: f64,
        /// Print the summary, every stage's outcome and the iterations as
        /// one JSON object instead of the summary (the stages' lines go to
        /// stderr).
        #[arg(long)]
        json: bool,
        /// Write that JSON to FILE.
        #[arg(long, value_name = "FILE")]
        json_out: Option<PathBuf>,
        /// Draw the relay oscillation, the bias adjustment and the responses before and after tuning.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Write the tuned gains for `supervisor run --rig pushpull --gains FILE`.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Record every stage in one file: FILE.csv or FILE.mcap.
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// Convert an MCAP recording back to the CSV and events file that
    /// `--record FILE.csv` writes for the same run.
    Export {
        /// The recording (`--record FILE.mcap`).
        mcap: PathBuf,
        /// The CSV to write.
        #[arg(long)]
        csv: PathBuf,
        /// The events file to write (default: beside the CSV, as
        /// `--record` puts it: OUT.events.csv).
        #[arg(long)]
        events: Option<PathBuf>,
    },
    /// Print the design of a rig from its rig file: Table 2 (seed 000) for
    /// the suspension, the model's wn0 for the push-pull axis, K_LSDP
    /// (appendix B of seed 002) for the bearing, the tutorial's pole
    /// placement for the ball.
    Design {
        #[arg(long, default_value = "suspension")]
        rig: String,
        /// One JSON object instead of the table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        args: supervisor::design_args::DesignArgs,
    },
    /// Run a stack in real time and SIGKILL a random child every few
    /// seconds (seeded): report how long each recovery took, whether the
    /// supervisor killed a healthy child, face hits and files left. Fails
    /// unless every kill recovered, nobody was blamed wrongly, no face was
    /// touched and nothing was left (exit 3).
    Soak {
        /// Built-in rig name or path to a rig file.
        #[arg(long, default_value = "suspension")]
        rig: String,
        /// Stack name.
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
        /// How many kills.
        #[arg(long, default_value_t = 100, allow_hyphen_values = true)]
        kills: u32,
        /// Seed of the kills' times and victims.
        #[arg(long, default_value_t = 1, allow_hyphen_values = true)]
        seed: u64,
        /// Seconds between kills, LO..HI (drawn uniformly).
        #[arg(long, default_value = "4..6", allow_hyphen_values = true)]
        interval: String,
        /// Real-time setup of the children: off, warn or strict.
        #[arg(long, default_value = "warn")]
        rt: RtMode,
        /// Also write the run's recording: FILE.csv (events beside) or FILE.mcap.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Print the report as one JSON object instead of the text.
        #[arg(long)]
        json: bool,
        /// Write the report as JSON to FILE.
        #[arg(long, value_name = "FILE")]
        json_out: Option<PathBuf>,
        /// The controller file control-proc runs (as `run --controller`).
        #[arg(long, visible_alias = "gains")]
        controller: Option<String>,
        /// A controller of one's own in control-proc's place (as `run
        /// --controller-cmd`).
        #[arg(long, value_name = "COMMAND")]
        controller_cmd: Option<String>,
    },
    /// Run a rig file over a grid or a seeded random set of values at any
    /// of its TOML paths, each case with the sim clock, in parallel, and
    /// write one summary row per case (overshoot, settling, peak error,
    /// touch-downs, stable or not).
    Sweep {
        /// Built-in rig name or path to a rig file.
        #[arg(long, default_value = "suspension")]
        rig: String,
        /// PATH=VALUES, repeatable: magnet.mass_kg=1.5,2,2.5 (a list), or
        /// magnet.mass_kg=1.5..2.5x5 (5 points of a range; a range without
        /// xN has 5 in a grid, and is drawn uniformly with --random).
        #[arg(long = "set", required = true)]
        set: Vec<String>,
        /// Instead of the grid, this many cases drawn at random (--seed).
        #[arg(long)]
        random: Option<usize>,
        /// Seed of --random's draws.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Seconds of simulated time per case.
        #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
        duration: f64,
        /// Gap reference SPEC, as for `run`.
        #[arg(long)]
        reference: Option<String>,
        /// Force SPEC, as for `run`.
        #[arg(long)]
        force: Option<String>,
        /// The controller file every case runs (as `run --controller`).
        #[arg(long, visible_alias = "gains")]
        controller: Option<String>,
        /// Sensor noise seed of every case (default: the rig file's).
        #[arg(long)]
        noise_seed: Option<u64>,
        /// Worker threads (default: every core this process may use).
        #[arg(long)]
        jobs: Option<usize>,
        /// Write the summary as CSV here, or to stdout with `-` (default:
        /// to stdout, unless --json).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Print the summary as one JSON object instead of the CSV.
        #[arg(long)]
        json: bool,
        /// Write the summary as JSON to FILE.
        #[arg(long, value_name = "FILE")]
        json_out: Option<PathBuf>,
    },
    /// Remove what a stack left in /dev/shm and its root path.
    Clean {
        #[arg(long, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
        name: String,
    },
    /// Print a shell completion script: `supervisor completions bash >
    /// ~/.local/share/bash-completion/completions/supervisor`.
    Completions {
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// The contract a controller of one's own keeps with a rig's stack:
    /// services, payload layouts, type names and rules, generated from the
    /// Rust types.
    Contract {
        /// Built-in rig name or path to a rig file.
        #[arg(long, default_value = "suspension")]
        rig: String,
        /// As a Python module of ctypes structures (checks its layouts on import).
        #[arg(long, conflicts_with_all = ["c", "json"])]
        python: bool,
        /// As a C header (checks its layouts when compiled).
        #[arg(long, conflicts_with = "json")]
        c: bool,
        /// As one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The rigs: which are built in, and what a controller of one reads
    /// and writes.
    Rig {
        #[command(subcommand)]
        command: RigCmd,
    },
    /// Write the man pages (roff): supervisor.1 and supervisor-COMMAND.1
    /// for each subcommand into DIR; without --out, supervisor.1 to stdout.
    Man {
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// One end of the raw iceoryx2 hop baseline (started by the supervisor).
    #[command(hide = true)]
    HopProbe {
        #[arg(long, value_enum)]
        role: supervisor::baseline::HopRole,
        #[arg(long, allow_hyphen_values = true)]
        name: String,
        /// Seconds from the start epoch.
        #[arg(long, allow_hyphen_values = true)]
        duration: f64,
        /// Samples per second.
        #[arg(long, allow_hyphen_values = true)]
        rate: f64,
        #[arg(long)]
        cpu: Option<usize>,
        #[arg(long, allow_hyphen_values = true)]
        priority: Option<i32>,
    },
}

/// `supervisor design` of a rig with no design tools of its own: the
/// report its folder gives, and its controller file written to `out`.
struct DesignCommand<'a>(&'a supervisor::design_args::DesignArgs);

impl RigVisitor for DesignCommand<'_> {
    type Output = anyhow::Result<DesignReport>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        let file = rig.controller_file()?;
        self.0.refuse_for(R::KIND.as_str(), file.is_some())?;
        let mut report = rig.design_report()?;
        if let (Some(path), Some(text)) = (&self.0.out, file) {
            supervisor::design_args::write_controller_file(&rig, path, &text)?;
            report.json["out"] = serde_json::json!(path.display().to_string());
            report.text.push_str(&format!(
                "controller file written to {} (run it with `supervisor run --controller {}`)\n",
                path.display(),
                path.display()
            ));
        }
        Ok(report)
    }
}

/// `supervisor rig show`: the controller interface of whichever rig the
/// rig file describes.
struct InterfaceCommand;

impl RigVisitor for InterfaceCommand {
    type Output = maglev::rigs::interface::ControllerInterface;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        rig.controller_interface()
    }
}

/// `supervisor soak` on whichever rig the rig file describes.
struct SoakCommand(supervisor::soak::SoakArgs);

impl RigVisitor for SoakCommand {
    type Output = anyhow::Result<supervisor::soak::SoakReport>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        supervisor::soak::soak(rig, &self.0)
    }
}

/// `supervisor run` on whichever rig the rig file describes.
struct RunCommand {
    args: run::RunArgs,
    daemon: bool,
    pid_file: Option<PathBuf>,
    json: bool,
}

impl RigVisitor for RunCommand {
    type Output = anyhow::Result<()>;

    fn visit<R: Rig>(self, rig: R) -> anyhow::Result<()> {
        let clock = self.args.clock;
        let plan = run::plan(rig, self.args)?;
        let span = match plan.ticks {
            Some(n) => format!("{:.3} s", n as f64 * plan.rig.period_s()),
            None => "until stopped (Ctrl-C)".to_string(),
        };
        if clock == maglev_stack::clock::RunClock::Sim {
            if self.daemon {
                anyhow::bail!("--daemon: a --clock sim run has no stack to watch or steer; run it in the foreground");
            }
            tracing::info!(
                "rig '{}' ({}), sim clock (one process), {span}",
                plan.rig.name(),
                R::KIND.as_str(),
            );
        } else {
            tracing::info!(
                "stack '{}', rig '{}' ({}), {} clock, {span}; watch it with `supervisor monitor --name {}`",
                plan.stack,
                plan.rig.name(),
                R::KIND.as_str(),
                clock.as_str(),
                plan.stack
            );
        }
        if self.daemon {
            let d = maglev_stack::daemon::detach(&plan.stack, self.pid_file)?;
            return match self.json {
                true => maglev_stack::output::json(&d.json()),
                false => maglev_stack::output::println(&d.text()),
            };
        }
        if clock != maglev_stack::clock::RunClock::Sim && maglev_stack::progress::visible() {
            tracing::info!(
                "{}",
                maglev_stack::status::hint(&plan.stack, &plan.rig, plan.args.clock)
            );
        }
        let _pid = self
            .pid_file
            .map(maglev_stack::daemon::PidFile::create)
            .transpose()?;
        let s = run::run(&plan)?;
        if self.json {
            let mut v = run::summary_json(&s);
            v["stack"] = match clock {
                maglev_stack::clock::RunClock::Sim => serde_json::Value::Null,
                _ => plan.stack.to_string().into(),
            };
            v["kind"] = R::KIND.as_str().into();
            maglev_stack::output::json(&v)?;
        } else {
            maglev_stack::output::print(&run::summary_text(&s))?;
        }
        if !s.problems.is_empty() {
            return Err(Exit::Failed.error(s.problems.join("; ")));
        }
        Ok(())
    }
}

fn main() {
    let cli = Cli::parse();
    maglev_stack::log::init(cli.verbose, cli.quiet);
    if let Err(e) = dispatch(cli) {
        tracing::error!("{e:#}");
        std::process::exit(maglev_stack::exit::code_of(&e));
    }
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

/// `supervisor man`: the page of `cmd`, and with `dir` one per visible
/// subcommand (`supervisor-run.1`, ...), written there.
fn man_pages(dir: Option<&std::path::Path>) -> anyhow::Result<()> {
    let mut cmd = Cli::command();
    cmd.build();
    let render = |c: clap::Command| -> anyhow::Result<Vec<u8>> {
        let mut buf = Vec::new();
        clap_mangen::Man::new(c).render(&mut buf)?;
        Ok(buf)
    };
    let Some(dir) = dir else {
        maglev_stack::output::write(&render(cmd)?)?;
        return Ok(());
    };
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    let mut write = |name: String, page: Vec<u8>| -> anyhow::Result<()> {
        let path = dir.join(format!("{name}.1"));
        std::fs::write(&path, page).with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path.display().to_string());
        Ok(())
    };
    for sub in cmd
        .get_subcommands()
        .filter(|c| !c.is_hide_set() && c.get_name() != "help")
    {
        // A command's name is a &'static str here: a few bytes, once.
        let name: &'static str =
            Box::leak(format!("supervisor-{}", sub.get_name()).into_boxed_str());
        let page = sub.clone().name(name).version(supervisor::VERSION);
        write(name.to_string(), render(page)?)?;
    }
    write("supervisor".to_string(), render(cmd)?)?;
    maglev_stack::output::println(&format!("wrote {}", written.join(", ")))
}

/// `supervisor rig list|show`.
fn rig_command(command: RigCmd) -> anyhow::Result<()> {
    match command {
        RigCmd::List { json } => {
            let lines: Vec<String> = maglev::rigs::registry::BUILT_IN
                .iter()
                .map(|(name, text)| {
                    let kind = AnyRig::parse(text, name).map(|r| r.kind().as_str());
                    let kind = kind.unwrap_or("unreadable");
                    if json {
                        serde_json::json!({ "name": name, "kind": kind }).to_string()
                    } else {
                        format!("{name:<12} {kind}")
                    }
                })
                .collect();
            maglev_stack::output::println(&lines.join("\n"))
        }
        RigCmd::Show { rig, json } => {
            let interface = AnyRig::load(&rig)?.visit(InterfaceCommand);
            if json {
                maglev_stack::output::println(&serde_json::to_string_pretty(&interface)?)
            } else {
                maglev_stack::output::print(&interface.text())
            }
        }
        RigCmd::Check {
            rig,
            controller,
            json,
        } => {
            let (report, text) = AnyRig::load(&rig)?.visit(CheckCommand(&controller))?;
            if json {
                maglev_stack::output::println(&serde_json::to_string_pretty(&report)?)
            } else {
                maglev_stack::output::print(&text)
            }
        }
    }
}

/// `supervisor contract`: the contract of whichever rig the rig file describes.
struct ContractCommand;

impl RigVisitor for ContractCommand {
    type Output = maglev::rigs::contract::Contract;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        maglev::rigs::contract::of(&rig)
    }
}

/// `supervisor rig check`: the rig's own loader first (what a control
/// process runs), then the report of the closed loops.
struct CheckCommand<'a>(&'a str);

impl RigVisitor for CheckCommand<'_> {
    type Output = anyhow::Result<(serde_json::Value, String)>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        let choice = maglev::rigs::ControllerChoice {
            file: Some(self.0.to_string()),
        };
        rig.controller(&choice)?;
        Ok(maglev::rigs::controller_file::check_report(
            self.0,
            &rig.controller_interface(),
        )?)
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    // No subcommand: `supervisor run` with every default.
    let cmd = match cli.command {
        Some(c) => c,
        None => Cli::parse_from(["supervisor", "run"])
            .command
            .context("the default command")?,
    };
    match cmd {
        Cmd::Run {
            trigger,
            daemon,
            pid_file,
            cores,
            priority,
            rig,
            name,
            clock,
            duration,
            reference,
            force,
            record,
            seed,
            rt,
            controller,
            controller_cmd,
            set,
            foxglove,
            zenoh,
            json,
        } => {
            maglev_bus::install_shutdown_handler()?;
            let values = set
                .iter()
                .map(|s| supervisor::sweep::Axis::parse_single(s))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let loaded = AnyRig::load_with(&rig, &values)?;
            let args = run::RunArgs {
                rig: rig.clone(),
                name,
                clock,
                duration,
                reference,
                force,
                record,
                seed,
                rt,
                bin_dir: launch::default_bin_dir()?,
                trigger,
                cores: cores
                    .as_deref()
                    .map(maglev_stack::placement::parse_cores)
                    .transpose()?,
                priority,
                controller,
                controller_cmd,
                foxglove: foxglove
                    .as_deref()
                    .map(supervisor::bridge::parse_addr)
                    .transpose()?,
                zenoh: zenoh.args()?.map(|z| z.flags()),
            };
            loaded.visit(RunCommand {
                args,
                daemon,
                pid_file,
                json,
            })
        }
        Cmd::Soak {
            rig,
            name,
            kills,
            seed,
            interval,
            rt,
            record,
            json,
            json_out,
            controller,
            controller_cmd,
        } => {
            maglev_bus::install_shutdown_handler()?;
            let args = supervisor::soak::SoakArgs {
                rig: rig.clone(),
                name,
                kills,
                seed,
                interval_s: supervisor::soak::parse_interval(&interval)?,
                rt,
                bin_dir: launch::default_bin_dir()?,
                record,
                controller,
                controller_cmd,
            };
            let report = AnyRig::load(&rig)?.visit(SoakCommand(args))?;
            if let Some(p) = &json_out {
                write_json(p, &report.json())?;
            }
            if json {
                maglev_stack::output::json(&report.json())?;
            } else {
                maglev_stack::output::print(&report.text())?;
            }
            if !report.passed() {
                return Err(Exit::Failed.error(format!(
                    "the soak failed: see the report {}",
                    if json { "(\"passed\": false)" } else { "above" }
                )));
            }
            Ok(())
        }
        Cmd::Sweep {
            rig,
            set,
            random,
            seed,
            duration,
            reference,
            force,
            controller,
            noise_seed,
            jobs,
            csv,
            json,
            json_out,
        } => {
            maglev_bus::install_shutdown_handler()?;
            use supervisor::sweep;
            let axes = set
                .iter()
                .map(|s| sweep::Axis::parse(s))
                .collect::<anyhow::Result<Vec<_>>>()?;
            if jobs == Some(0) {
                anyhow::bail!("--jobs 0: give at least one worker thread");
            }
            if json && csv.as_deref().is_some_and(|p| p.as_os_str() == "-") {
                anyhow::bail!("--csv - and --json would both print to stdout: give --csv a FILE, or --json-out FILE");
            }
            let args = sweep::SweepArgs {
                rig,
                axes,
                design: match random {
                    Some(cases) => sweep::Design::Random { cases, seed },
                    None => sweep::Design::Grid,
                },
                duration_s: duration,
                reference,
                force,
                controller,
                seed: noise_seed,
                jobs,
                progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
            };
            let summary = sweep::run(&args)?;
            match &csv {
                Some(p) => write_out(p, &summary.csv())?,
                None if !json => maglev_stack::output::print(&summary.csv())?,
                None => {}
            }
            if let Some(p) = &json_out {
                write_json(p, &summary.json())?;
            }
            if json {
                maglev_stack::output::json(&summary.json())?;
            }
            tracing::info!("{}", summary.brief());
            Ok(())
        }
        Cmd::Latency {
            rig,
            name,
            duration,
            load,
            cores,
            trigger,
            rt,
            priority,
            json,
            json_out,
            histogram,
            plot,
            controller,
            controller_cmd,
            record,
        } => {
            maglev_bus::install_shutdown_handler()?;
            let args = latency::LatencyArgs {
                rig,
                name,
                duration_s: duration,
                load,
                cores: cores
                    .as_deref()
                    .map(maglev_stack::placement::parse_cores)
                    .transpose()?,
                trigger,
                rt,
                priority,
                bin_dir: launch::default_bin_dir()?,
                controller,
                controller_cmd,
                record,
            };
            let m = latency::measure(&args)?;
            if json {
                maglev_stack::output::json(&m.json())?;
            } else {
                maglev_stack::output::print(&m.table())?;
            }
            if let Some(p) = json_out {
                write_json(&p, &m.json())?;
            }
            if let Some(p) = histogram {
                std::fs::write(&p, latency::histogram_text(&m.series()))
                    .with_context(|| format!("cannot write {}", p.display()))?;
            }
            if let Some(p) = plot {
                let budgets: Vec<(&str, f64)> = [
                    ("sensor period", m.sensor_period_us),
                    ("chopper period", m.chopper_period_us),
                ]
                .into_iter()
                .filter(|(_, us)| us.is_finite())
                .collect();
                supervisor::plot::latency_plot(
                    &p,
                    "maglev latency: loops, hops and baselines",
                    &m.series(),
                    &budgets,
                )?;
            }
            Ok(())
        }
        Cmd::Ctl {
            name,
            connect,
            json,
            words,
        } => {
            let status = matches!(words.as_slice(), [w] if w == "status");
            let mut words = words;
            if json && status {
                words.push("--json".into());
            }
            let (ok, text) = if connect.connect.is_empty() {
                maglev_stack::ctl::send(&name, &words)?
            } else {
                let session = supervisor::remote::client::connect(&connect.connect)?;
                supervisor::remote::client::ctl(&session, &connect.connect, &name, &words)?
            };
            let status_json =
                words.first().is_some_and(|w| w == "status") && words.iter().any(|w| w == "--json");
            match (ok, json, status_json) {
                // The supervisor's own object, pretty.
                (true, _, true) => match serde_json::from_str::<serde_json::Value>(&text) {
                    Ok(v) => maglev_stack::output::json(&v)?,
                    Err(_) => maglev_stack::output::println(&text)?,
                },
                (_, true, _) => maglev_stack::output::json(&serde_json::json!({
                    "stack": name,
                    "request": words.join(" "),
                    "ok": ok,
                    "answer": text,
                }))?,
                (true, false, _) => maglev_stack::output::println(&text)?,
                (false, false, _) => {}
            }
            if ok {
                Ok(())
            } else {
                anyhow::bail!("{text}")
            }
        }
        Cmd::Bridge {
            name,
            foxglove,
            zenoh,
        } => {
            let zenoh = zenoh.args()?;
            // Foxglove on its default address unless only Zenoh was asked for.
            let foxglove = match (foxglove, &zenoh) {
                (Some(a), _) => Some(a),
                (None, None) => Some(supervisor::bridge::DEFAULT_FOXGLOVE.to_string()),
                (None, Some(_)) => None,
            };
            supervisor::bridge::run(&supervisor::bridge::BridgeArgs {
                name,
                foxglove: foxglove
                    .as_deref()
                    .map(supervisor::bridge::parse_addr)
                    .transpose()?,
                zenoh,
            })
        }
        Cmd::Record {
            connect,
            name,
            out,
            duration,
            json,
        } => {
            let d = duration
                .map(|d| maglev::spec::check_seconds("--duration", d))
                .transpose()?;
            if connect.connect.is_empty() {
                anyhow::bail!("supervisor record: give --connect tcp/HOST:PORT (a stack here records itself: `supervisor run --record FILE`)");
            }
            let session = supervisor::remote::client::connect(&connect.connect)?;
            let r = supervisor::remote::client::record(&session, &name, &out, d)?;
            let stack = r
                .keys
                .as_ref()
                .map_or(name.clone(), |k| format!("{}/{}", k.host, k.stack));
            if json {
                maglev_stack::output::json(&serde_json::json!({
                    "stack": stack,
                    "out": out.display().to_string(),
                    "rows": r.rows,
                    "events": r.events,
                    "ended": r.why,
                }))
            } else {
                maglev_stack::output::println(&format!(
                    "recorded {} rows and {} events of stack {stack} to {} ({})",
                    r.rows,
                    r.events,
                    out.display(),
                    r.why
                ))
            }
        }
        Cmd::List { connect, json } => {
            let now = maglev_stack::info::unix_now_s();
            if !connect.connect.is_empty() {
                let session = supervisor::remote::client::connect(&connect.connect)?;
                let stacks = supervisor::remote::client::list(&session)?;
                return if json {
                    maglev_stack::output::json(&supervisor::remote::client::list_json(&stacks, now))
                } else {
                    maglev_stack::output::print(&supervisor::remote::client::list_text(
                        &stacks, now,
                    ))
                };
            }
            let l = maglev_stack::info::scan();
            if json {
                maglev_stack::output::json(&maglev_stack::info::list_json(&l, now))
            } else {
                maglev_stack::output::print(&maglev_stack::info::list_text(&l, now))
            }
        }
        Cmd::Logs { name, follow } => maglev_stack::logs::print(&name, follow),
        Cmd::Stop { name, timeout } => {
            let t = maglev::spec::check_seconds("--timeout", timeout)?;
            let s = maglev_stack::ctl::stop(&name, t)?;
            maglev_stack::output::println(&format!(
                "stopped stack '{name}'{} in {:.1} s",
                s.pid
                    .map(|p| format!(" (supervisor pid {p})"))
                    .unwrap_or_default(),
                s.waited.as_secs_f64()
            ))
        }
        Cmd::Completions { shell } => {
            let mut buf = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "supervisor", &mut buf);
            maglev_stack::output::write(&buf).map(drop)
        }
        Cmd::Man { out } => man_pages(out.as_deref()),
        Cmd::Rig { command } => rig_command(command),
        Cmd::Contract {
            rig,
            python,
            c,
            json,
        } => {
            let contract = AnyRig::load(&rig)?.visit(ContractCommand);
            let text = if python {
                contract.python()
            } else if c {
                contract.c_header()
            } else if json {
                format!("{}\n", serde_json::to_string_pretty(&contract)?)
            } else {
                contract.text()
            };
            maglev_stack::output::print(&text)
        }
        Cmd::Monitor {
            name,
            connect,
            json,
            duration,
            control,
        } => {
            let remote = if connect.connect.is_empty() {
                None
            } else {
                Some(supervisor::remote::client::connect(&connect.connect)?)
            };
            if json {
                let d = duration
                    .map(|d| maglev::spec::check_seconds("--duration", d))
                    .transpose()?;
                let Some(session) = &remote else {
                    return supervisor::monitor::run_json(&name, d);
                };
                return supervisor::remote::client::monitor_json(session, &name, d);
            }
            if !control {
                return match &remote {
                    None => supervisor::monitor::run_tui(&name, None),
                    Some(session) => supervisor::remote::client::monitor_tui(session, &name, None),
                };
            }
            // The keys send absolute values, stepped from what the
            // stack's newest telemetry shows.
            let stack = name.clone();
            let remote_tui = remote.clone();
            let endpoints = connect.connect.clone();
            let mut send = move |key: supervisor::monitor::ControlKey,
                                 setting: supervisor::monitor::Setting|
                  -> anyhow::Result<String> {
                let words = setting.words(key)?;
                let (_, text) = match &remote {
                    None => maglev_stack::ctl::send(&stack, &words)?,
                    Some(session) => {
                        supervisor::remote::client::ctl(session, &endpoints, &stack, &words)?
                    }
                };
                Ok(text)
            };
            match &remote_tui {
                None => supervisor::monitor::run_tui(&name, Some(&mut send)),
                Some(session) => {
                    supervisor::remote::client::monitor_tui(session, &name, Some(&mut send))
                }
            }
        }
        Cmd::Design { rig, json, args } => {
            let loaded = AnyRig::load(&rig)?;
            let report = match loaded {
                // The bearing's design tools: methods, evaluation, plots.
                AnyRig::Bearing(r) => supervisor::design_args::run_bearing(&r, &args)?,
                other => other.visit(DesignCommand(&args))?,
            };
            if json {
                maglev_stack::output::println(&serde_json::to_string_pretty(&report.json)?)?;
            } else {
                maglev_stack::output::print(&report.text)?;
            }
            Ok(())
        }
        Cmd::Tune {
            rig,
            name,
            clock,
            zeta,
            wn_star,
            json,
            json_out,
            plot,
            out,
            record,
        } => {
            StackName::new(&name)?;
            let rig_arg = rig.clone();
            let rig = match AnyRig::load(&rig)? {
                AnyRig::PushPull(r) => r,
                other => anyhow::bail!(
                    "rig '{rig}' is a {} rig; tuning is for the push-pull axis (--rig pushpull)",
                    other.kind().as_str()
                ),
            };
            let opts = supervisor::tune::TuneOptions {
                rig_arg: rig_arg.clone(),
                name,
                clock,
                targets: maglev::rigs::pushpull::tune::Targets { zeta, wn_star },
                json_out,
                json_stdout: json,
                plot,
                bin_dir: launch::default_bin_dir()?,
                record,
            };
            let report = supervisor::tune::run(&rig, &opts)?;
            if let Some(path) = out {
                match maglev::rigs::pushpull::Gains::from_report(&rig, &report) {
                    Some(g) => {
                        let header = "The push-pull axis's PD law as `supervisor tune --out FILE` found it\n\
                                      (seed 001, Fig. 1): run it with `supervisor run --rig pushpull --controller FILE`.";
                        let method =
                            "auto-tuning of seed 001: sensor calibration, relay feedback, bias \
                                      integrator, initial-value responses (eq. 19)";
                        let text = g.to_controller_file(&rig, method).to_toml(header);
                        supervisor::design_args::write_controller_file(&*rig, &path, &text)?
                    }
                    None => tracing::warn!(
                        "the tuning did not succeed: no gains written to {}",
                        path.display()
                    ),
                }
            }
            if !report.succeeded {
                return Err(Exit::Failed.error(
                    "the tuning did not succeed: a stage failed (see its line); both coils are off",
                ));
            }
            Ok(())
        }
        Cmd::Export { mcap, csv, events } => {
            let events = events.unwrap_or_else(|| maglev_stack::record::events_path(&csv));
            let done = maglev_stack::export::export(&mcap, &csv, &events)?;
            if done.truncated {
                tracing::warn!(
                    "{} ends in the middle of a record (its run did not end cleanly): exported \
                     the rows and events of its complete chunks; what came after them is lost",
                    mcap.display()
                );
            }
            tracing::info!(
                "{} rows of a {} recording to {}, {} events to {}",
                done.rows,
                done.kind.as_str(),
                csv.display(),
                done.events,
                events.display()
            );
            Ok(())
        }
        Cmd::Clean { name } => {
            let stack = StackName::new(&name)?;
            let r = maglev_bus::reclaim(&stack).context("cleaning")?;
            maglev_stack::output::println(&format!(
                "removed {} and {} dead node(s) of stack '{}'",
                r.removed, r.dead_nodes, stack
            ))
        }
        Cmd::HopProbe {
            role,
            name,
            duration,
            rate,
            cpu,
            priority,
        } => supervisor::baseline::hop_probe(role, &name, duration, rate, cpu, priority),
    }
}
