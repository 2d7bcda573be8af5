//! supervisor: starts, drives and records a stack; reports its design.

use anyhow::Context;
use clap::{Parser, Subcommand};
use maglev::rig::RigFile;
use maglev::rigs::registry::AnyRig;
use maglev::rigs::registry::RigVisitor;
use maglev::rigs::Rig;
use maglev_bus::{RtMode, StackName, Trigger};
use std::path::PathBuf;
use supervisor::{design, latency, launch, run};

#[derive(Debug, Parser)]
#[command(
    name = "supervisor",
    about = "Runs, designs and cleans up maglev rig stacks"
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

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Start the plant, sensor and controller processes and run the rig.
    Run {
        /// Built-in rig name or path to a rig file.
        #[arg(long, default_value = "suspension")]
        rig: String,
        /// Stack name: its shared-memory files never meet another stack's.
        #[arg(long, default_value = "maglev", allow_hyphen_values = true)]
        name: String,
        /// realtime: four processes on deadlines; lockstep: four processes,
        /// one tick at a time; sim: one process, the same recording as
        /// lockstep, no monitor or ctl.
        #[arg(long, value_enum, default_value_t = run::RunClock::Realtime)]
        clock: run::RunClock,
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
        /// Write one CSV row per sensor sample.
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
        /// rig file's; none with --rt off).
        #[arg(long, allow_hyphen_values = true)]
        priority: Option<i32>,
        /// Bearing rig: the controller file control-proc runs
        /// (`supervisor design --rig bearing --out FILE`; default K_LSDP).
        #[arg(long)]
        controller: Option<String>,
        /// Push-pull rig: the gains `supervisor tune --out FILE` wrote
        /// (default: the rig file's PD gains, uncalibrated).
        #[arg(long)]
        gains: Option<String>,
    },
    /// Measure every loop and hop in real time against the 5 kHz and 500 Hz
    /// budgets, then cyclictest and a raw iceoryx2 hop on the same cores.
    Latency {
        #[arg(long, default_value = "suspension")]
        rig: String,
        #[arg(long, default_value = "latency", allow_hyphen_values = true)]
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
        /// Write the report as one JSON object.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the distributions in cyclictest's histogram format.
        #[arg(long)]
        histogram: Option<PathBuf>,
        /// Draw the distributions (log scale, budgets marked) as a PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Bearing rig: the controller file control-proc runs
        /// (`supervisor design --rig bearing --out FILE`).
        #[arg(long)]
        controller: Option<String>,
    },
    /// Send a command to a running stack: status | setpoint 5.5mm | force 2N |
    /// stop | restart control-proc.
    Ctl {
        #[arg(long, default_value = "maglev", allow_hyphen_values = true)]
        name: String,
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        words: Vec<String>,
    },
    /// Attach to a running stack: a terminal UI, or JSON lines with --json.
    Monitor {
        #[arg(long, default_value = "maglev", allow_hyphen_values = true)]
        name: String,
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
        #[arg(long, default_value = "tune", allow_hyphen_values = true)]
        name: String,
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: supervisor::tune::Clock,
        /// Damping ratio of the reference model.
        #[arg(long, default_value_t = 0.5, allow_hyphen_values = true)]
        zeta: f64,
        /// Natural frequency of the reference model, in units of the identified wn0.
        #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
        wn_star: f64,
        /// Write the summary, every stage's outcome and the iterations as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Draw the relay oscillation, the bias adjustment and the responses before and after tuning.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Write the tuned gains for `supervisor run --rig pushpull --gains FILE`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print the design of a rig: Table 2 (seed 000) for the suspension,
    /// the model's wn0 for the push-pull axis, K_LSDP (appendix B of seed
    /// 002) for the bearing.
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
    /// supervisor killed a healthy child, face hits and files left. Exits 1
    /// unless every kill recovered, nobody was blamed wrongly, no face was
    /// touched and nothing was left.
    Soak {
        /// Built-in rig name or path to a rig file.
        #[arg(long, default_value = "suspension")]
        rig: String,
        /// Stack name.
        #[arg(long, default_value = "soak", allow_hyphen_values = true)]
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
        /// Also write the run's recording (CSV, with its events file).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Write the report as JSON to FILE, or to stdout with `-`.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Bearing rig: the controller file; push-pull: the gains file.
        #[arg(long)]
        controller: Option<String>,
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
        /// Bearing rig: the controller file every case runs.
        #[arg(long)]
        controller: Option<String>,
        /// Sensor noise seed of every case (default: the rig file's).
        #[arg(long)]
        noise_seed: Option<u64>,
        /// Worker threads (default: every core this process may use).
        #[arg(long)]
        jobs: Option<usize>,
        /// Write the summary as CSV here (default: to stdout, unless --json).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Write the summary as JSON here (- for stdout).
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Remove what a stack left in /dev/shm and its root path.
    Clean {
        #[arg(long, default_value = "maglev", allow_hyphen_values = true)]
        name: String,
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
        if clock == run::RunClock::Sim {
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
            return supervisor::daemon::detach(&plan.stack, self.pid_file);
        }
        if clock != run::RunClock::Sim && supervisor::progress::visible() {
            tracing::info!("{}", supervisor::status::hint(&plan));
        }
        let _pid = self
            .pid_file
            .map(supervisor::daemon::PidFile::create)
            .transpose()?;
        let s = run::run(&plan)?;
        supervisor::output::print(&run::summary_text(&s))?;
        if !s.problems.is_empty() {
            anyhow::bail!("{}", s.problems.join("; "));
        }
        Ok(())
    }
}

fn main() {
    let cli = Cli::parse();
    supervisor::log::init(cli.verbose, cli.quiet);
    if let Err(e) = dispatch(cli) {
        tracing::error!("{e:#}");
        std::process::exit(1);
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    let cmd = cli.command.unwrap_or(Cmd::Run {
        rig: "suspension".into(),
        name: "maglev".into(),
        clock: run::RunClock::Realtime,
        duration: None,
        reference: None,
        force: None,
        record: None,
        seed: None,
        rt: RtMode::Warn,
        trigger: Trigger::Event,
        daemon: false,
        pid_file: None,
        cores: None,
        priority: None,
        controller: None,
        gains: None,
    });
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
            gains,
        } => {
            maglev_bus::install_shutdown_handler()?;
            let loaded = AnyRig::load(&rig)?;
            let pushpull = loaded.kind() == maglev::rig::RigKind::PushPull;
            let controller = match (controller, gains) {
                (Some(_), _) if pushpull => anyhow::bail!(
                    "--controller is for the bearing; the push-pull axis takes --gains FILE (`supervisor tune --out FILE`)"
                ),
                (_, Some(_)) if !pushpull => {
                    anyhow::bail!("--gains is for the push-pull axis (--rig pushpull)")
                }
                (c, g) => c.or(g),
            };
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
                    .map(supervisor::placement::parse_cores)
                    .transpose()?,
                priority,
                controller,
            };
            loaded.visit(RunCommand {
                args,
                daemon,
                pid_file,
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
            controller,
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
            };
            let report = AnyRig::load(&rig)?.visit(SoakCommand(args))?;
            match json.as_deref() {
                Some(p) if p.as_os_str() == "-" => {
                    supervisor::output::println(&report.json().to_string())?
                }
                Some(p) => std::fs::write(p, report.json().to_string())
                    .with_context(|| format!("cannot write {}", p.display()))?,
                None => {}
            }
            if json.as_deref().is_none_or(|p| p.as_os_str() != "-") {
                supervisor::output::print(&report.text())?;
            }
            if !report.passed() {
                anyhow::bail!("the soak failed: see the report above");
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
            let write = |path: &PathBuf, text: String| -> anyhow::Result<()> {
                if path.as_os_str() == "-" {
                    supervisor::output::print(&text)
                } else {
                    std::fs::write(path, text)
                        .with_context(|| format!("cannot write {}", path.display()))
                }
            };
            match (&csv, &json) {
                (None, None) => supervisor::output::print(&summary.csv())?,
                _ => {
                    if let Some(p) = &csv {
                        write(p, summary.csv())?;
                    }
                    if let Some(p) = &json {
                        write(p, format!("{:#}\n", summary.json()))?;
                    }
                }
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
            histogram,
            plot,
            controller,
        } => {
            maglev_bus::install_shutdown_handler()?;
            let args = latency::LatencyArgs {
                rig,
                name,
                duration_s: duration,
                load,
                cores: cores
                    .as_deref()
                    .map(supervisor::placement::parse_cores)
                    .transpose()?,
                trigger,
                rt,
                priority,
                bin_dir: launch::default_bin_dir()?,
                controller,
            };
            let m = latency::measure(&args)?;
            supervisor::output::print(&m.table())?;
            if let Some(p) = json {
                std::fs::write(&p, serde_json::to_string_pretty(&m.json())?)
                    .with_context(|| format!("cannot write {}", p.display()))?;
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
        Cmd::Ctl { name, words } => {
            let (ok, text) = supervisor::ctl::send(&name, &words)?;
            if ok {
                supervisor::output::println(&text)?;
                Ok(())
            } else {
                anyhow::bail!("{text}")
            }
        }
        Cmd::Monitor {
            name,
            json,
            duration,
            control,
        } => {
            if json {
                let d = duration
                    .map(|d| maglev::spec::check_seconds("--duration", d))
                    .transpose()?;
                return supervisor::monitor::run_json(&name, d);
            }
            if !control {
                return supervisor::monitor::run_tui(&name, None);
            }
            // The keys send absolute values, starting from the rig's
            // nominal gap and no force.
            let rig = RigFile::load("suspension")?;
            let (mut reference, mut force) = (rig.magnet.nominal_gap_m, 0.0f64);
            let stack = name.clone();
            let mut send = move |key: supervisor::monitor::ControlKey| -> anyhow::Result<String> {
                use supervisor::monitor::{ControlKey as K, FORCE_STEP_N, SETPOINT_STEP_M};
                let words = match key {
                    K::SetpointUp => vec![
                        "setpoint".to_string(),
                        format!("{}mm", (reference + SETPOINT_STEP_M) * 1e3),
                    ],
                    K::SetpointDown => vec![
                        "setpoint".to_string(),
                        format!("{}mm", (reference - SETPOINT_STEP_M) * 1e3),
                    ],
                    K::ForceUp => vec!["force".to_string(), format!("{}N", force + FORCE_STEP_N)],
                    K::ForceDown => vec!["force".to_string(), format!("{}N", force - FORCE_STEP_N)],
                    K::ForceZero => vec!["force".to_string(), "0N".to_string()],
                };
                let (ok, text) = supervisor::ctl::send(&stack, &words)?;
                if ok {
                    match key {
                        K::SetpointUp => reference += SETPOINT_STEP_M,
                        K::SetpointDown => reference -= SETPOINT_STEP_M,
                        K::ForceUp => force += FORCE_STEP_N,
                        K::ForceDown => force -= FORCE_STEP_N,
                        K::ForceZero => force = 0.0,
                    }
                }
                Ok(text)
            };
            supervisor::monitor::run_tui(&name, Some(&mut send))
        }
        Cmd::Design { rig, json, args } => {
            let loaded = AnyRig::load(&rig)?;
            let kind = loaded.kind();
            let (v, text) = match loaded {
                AnyRig::Bearing(r) => supervisor::design_args::run_bearing(&r, &rig, &args)?,
                AnyRig::Suspension(r) => {
                    args.refuse_for(kind.as_str())?;
                    let v = design::report(&r);
                    let t = design::text(&v);
                    (v, t)
                }
                AnyRig::PushPull(r) => {
                    args.refuse_for(kind.as_str())?;
                    let v = supervisor::tune::design_report(&r);
                    let t = supervisor::tune::design_text(&v);
                    (v, t)
                }
            };
            if json {
                supervisor::output::println(&serde_json::to_string_pretty(&v)?)?;
            } else {
                supervisor::output::print(&text)?;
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
            plot,
            out,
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
                targets: maglev::tune::Targets { zeta, wn_star },
                json,
                plot,
                bin_dir: launch::default_bin_dir()?,
            };
            let report = supervisor::tune::run(&rig, &opts)?;
            if let Some(path) = out {
                match maglev::rigs::pushpull::Gains::from_report(&rig, &report) {
                    Some(g) => std::fs::write(&path, g.to_toml())
                        .with_context(|| format!("cannot write {}", path.display()))?,
                    None => tracing::warn!(
                        "the tuning did not succeed: no gains written to {}",
                        path.display()
                    ),
                }
            }
            if !report.succeeded {
                std::process::exit(1);
            }
            Ok(())
        }
        Cmd::Clean { name } => {
            let stack = StackName::new(&name)?;
            let r = maglev_bus::reclaim(&stack).context("cleaning")?;
            supervisor::output::println(&format!(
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
