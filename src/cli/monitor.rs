//! `aeroplant monitor [--instance NAME]`: the live terminal view of [`crate::monitor`].

use crate::ipc::IpcOptions;
use clap::Args;

/// `aeroplant monitor`.
#[derive(Debug, Clone, Args)]
pub struct MonitorArgs {
    /// Instance name of the server to watch (services `aeroplant/<INSTANCE>/...`).
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// iceoryx2 file prefix of the server's group of processes.
    #[arg(long, value_name = "PREFIX")]
    pub ipc_prefix: Option<String>,
    /// Redraw interval, ms.
    #[arg(long, default_value_t = 100)]
    pub refresh_ms: u64,
}

/// Runs the view until q, Esc or Ctrl-C.
pub fn run(args: &MonitorArgs) -> anyhow::Result<()> {
    let opts = IpcOptions {
        instance: args.instance.clone(),
        prefix: args.ipc_prefix.clone(),
    };
    crate::monitor::run_terminal(
        &opts,
        std::time::Duration::from_millis(args.refresh_ms.max(10)),
    )
}
