//! `supervisor completions`: print a shell completion script: `supervisor
//! completions bash > ~/.local/share/bash-
//! completion/completions/supervisor`.

use clap::CommandFactory;

#[derive(Debug, clap::Args)]
pub struct CompletionsCmd {
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

impl CompletionsCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let CompletionsCmd { shell } = self;
        let mut buf = Vec::new();
        clap_complete::generate(shell, &mut super::Cli::command(), "supervisor", &mut buf);
        maglev_stack::output::write(&buf).map(drop)
    }
}
