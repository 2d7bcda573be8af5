//! `supervisor run`: start the plant, sensor and controller processes and
//! run the rig.

use super::ZenohServe;
use maglev::rigs::registry::{AnyRig, RigVisitor};
use maglev::rigs::Rig;
use maglev_bus::{RtMode, Trigger};
use maglev_stack::clock::RunClock;
use maglev_stack::exit::Exit;
use maglev_stack::{launch, run, DEFAULT_STACK, STACK_ENV};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct RunCmd {
    /// Built-in rig name or path to a rig file.
    #[arg(long, default_value = maglev::rigs::registry::DEFAULT_RIG)]
    pub rig: String,
    /// Stack name: its shared-memory files never meet another stack's.
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    /// realtime: four processes on deadlines; lockstep: four processes,
    /// one tick at a time; sim: one process, the same recording as
    /// lockstep, no monitor or ctl.
    #[arg(long, value_enum, default_value_t = RunClock::Realtime)]
    pub clock: RunClock,
    /// Seconds of simulated time; default: until Ctrl-C or SIGTERM.
    #[arg(long, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Gap reference SPEC: const:6mm, step:6mm:5.5mm@2s,
    /// square:6mm:0.75mm:1Hz, sine:6mm:0.1mm:2Hz. Default: the rig's
    /// nominal gap.
    #[arg(long)]
    pub reference: Option<String>,
    /// Downward force SPEC, in newtons: const:2N, step:0N:2.5N@2s, ...
    #[arg(long)]
    pub force: Option<String>,
    /// Record the run: FILE.csv (one row per sensor sample, events
    /// beside) or FILE.mcap (a channel per topic, for Foxglove).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Sensor noise seed (default: the rig file's); `--noise-seed`, as in
    /// `sweep`, where `--seed` draws the cases.
    #[arg(long = "noise-seed", visible_alias = "seed", value_name = "N")]
    pub seed: Option<u64>,
    /// Real-time setup of the children: off, warn or strict.
    #[arg(long, default_value = "warn")]
    pub rt: RtMode,
    /// How control-proc is woken in real time.
    #[arg(long, value_enum, default_value_t = Trigger::Event)]
    pub trigger: Trigger,
    /// Detach: run in the background (log in /tmp/maglev/STACK.log).
    #[arg(long)]
    pub daemon: bool,
    /// Write the supervisor's pid here while it runs (default with
    /// --daemon: /tmp/maglev/STACK.pid); removed when it ends.
    #[arg(long)]
    pub pid_file: Option<PathBuf>,
    /// Cores for the children in real time: the plant on the first,
    /// sensor and controller on the second (default: the rig file's).
    #[arg(long, allow_hyphen_values = true)]
    pub cores: Option<String>,
    /// SCHED_FIFO priority of the children in real time (default: the
    /// rig file's, else 80; none with --rt off).
    #[arg(long, allow_hyphen_values = true)]
    pub priority: Option<i32>,
    /// The controller file control-proc runs (`supervisor design
    /// --rig R --out FILE`, or one of your own: docs/controllers.md),
    /// or the push-pull axis's gains file (also as --gains); default:
    /// the rig's built-in controller.
    #[arg(long, visible_alias = "gains")]
    pub controller: Option<String>,
    /// A controller of one's own, in any language: the shell command
    /// the supervisor starts in control-proc's place, with the stack
    /// in its environment (`supervisor contract`); lock-step and real
    /// time.
    #[arg(long, value_name = "COMMAND")]
    pub controller_cmd: Option<String>,
    /// Set a number of the rig file for this run: its dotted TOML path
    /// and a value in its SI unit (`--set magnet.mass_kg=5.5`);
    /// repeatable, checked as the rig file is.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Serve the telemetry to Foxglove at HOST:PORT (default
    /// 127.0.0.1:8765, loopback only): a `supervisor bridge` beside the stack.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = crate::bridge::DEFAULT_FOXGLOVE)]
    pub foxglove: Option<String>,
    /// A web page besides this host's and the Foxglove app's that may
    /// open the Foxglove view, as its browser sends it
    /// (https://studio.example.com), or * for any; repeatable.
    #[arg(long, value_name = "ORIGIN", requires = "foxglove")]
    pub foxglove_origin: Vec<String>,
    #[command(flatten)]
    pub zenoh: ZenohServe,
    /// Print the final summary as one JSON object (with --daemon: the
    /// detached supervisor's pid and files).
    #[arg(long)]
    pub json: bool,
}

impl RunCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let RunCmd {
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
            foxglove_origin,
            zenoh,
            json,
        } = self;
        maglev_bus::install_shutdown_handler()?;
        let values = set
            .iter()
            .map(|s| crate::sweep::Axis::parse_single(s))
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
                .map(crate::bridge::parse_addr)
                .transpose()?,
            foxglove_origins: crate::bridge::origin::Origins::parse(&foxglove_origin)?.flags(),
            zenoh: zenoh.args()?.map(|z| z.flags()),
            // With --daemon the detached supervisor writes it, under the lock.
            pid_file: if daemon { None } else { pid_file.clone() },
        };
        loaded.visit(RunCommand {
            args,
            daemon,
            pid_file,
            json,
        })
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
            None if self.daemon => {
                format!("until stopped (`supervisor stop --name {}`)", plan.stack)
            }
            None => "until stopped (Ctrl-C)".to_string(),
        };
        if clock == RunClock::Sim {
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
        if clock != RunClock::Sim && maglev_stack::progress::visible() {
            tracing::info!(
                "{}",
                maglev_stack::status::hint(&plan.stack, &plan.rig, plan.args.clock)
            );
        }
        let s = run::run(&plan)?;
        if self.json {
            let mut v = run::summary_json(&s);
            v["stack"] = match clock {
                RunClock::Sim => serde_json::Value::Null,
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
