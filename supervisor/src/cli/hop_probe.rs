//! `supervisor hop-probe`: one end of the raw iceoryx2 hop baseline
//! (started by the supervisor).

#[derive(Debug, clap::Args)]
pub struct HopProbeCmd {
    #[arg(long, value_enum)]
    pub role: crate::baseline::HopRole,
    #[arg(long, allow_hyphen_values = true)]
    pub name: String,
    /// Seconds from the start epoch.
    #[arg(long, allow_hyphen_values = true)]
    pub duration: f64,
    /// Samples per second.
    #[arg(long, allow_hyphen_values = true)]
    pub rate: f64,
    #[arg(long)]
    pub cpu: Option<usize>,
    #[arg(long, allow_hyphen_values = true)]
    pub priority: Option<i32>,
}

impl HopProbeCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let HopProbeCmd {
            role,
            name,
            duration,
            rate,
            cpu,
            priority,
        } = self;
        crate::baseline::hop_probe(role, &name, duration, rate, cpu, priority)
    }
}
