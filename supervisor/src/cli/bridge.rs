//! `supervisor bridge`: serve a running stack until it ends: its telemetry
//! to Foxglove (WebSocket, read-only), and to remote clients over Zenoh.

use super::ZenohServe;
use maglev_stack::{DEFAULT_STACK, STACK_ENV};

#[derive(Debug, clap::Args)]
pub struct BridgeCmd {
    #[arg(long, env = STACK_ENV, default_value = DEFAULT_STACK, allow_hyphen_values = true)]
    pub name: String,
    /// Serve Foxglove at HOST:PORT (0.0.0.0:8765: every interface; port
    /// 0: a free one, printed). The default without --zenoh-listen or
    /// --zenoh: 127.0.0.1:8765.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = crate::bridge::DEFAULT_FOXGLOVE)]
    pub foxglove: Option<String>,
    /// A web page besides this host's and the Foxglove app's that may
    /// open the Foxglove view, as its browser sends it
    /// (https://studio.example.com), or * for any; repeatable.
    #[arg(long, value_name = "ORIGIN")]
    pub foxglove_origin: Vec<String>,
    #[command(flatten)]
    pub zenoh: ZenohServe,
}

impl BridgeCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let BridgeCmd {
            name,
            foxglove,
            foxglove_origin,
            zenoh,
        } = self;
        let origins = crate::bridge::origin::Origins::parse(&foxglove_origin)?;
        let zenoh = zenoh.args()?;
        // Foxglove on its default address unless only Zenoh was asked for.
        let foxglove = match (foxglove, &zenoh) {
            (Some(a), _) => Some(a),
            (None, None) => Some(crate::bridge::DEFAULT_FOXGLOVE.to_string()),
            (None, Some(_)) => None,
        };
        crate::bridge::run(&crate::bridge::BridgeArgs {
            name,
            foxglove: foxglove
                .as_deref()
                .map(crate::bridge::parse_addr)
                .transpose()?,
            origins,
            zenoh,
        })
    }
}
