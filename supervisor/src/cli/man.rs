//! `supervisor man`: write the man pages (roff): supervisor.1 and
//! supervisor-COMMAND.1 for each subcommand into DIR; without --out,
//! supervisor.1 to stdout.

use anyhow::Context;
use clap::CommandFactory;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ManCmd {
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

impl ManCmd {
    pub fn run(self) -> anyhow::Result<()> {
        let ManCmd { out } = self;
        man_pages(out.as_deref())
    }
}

/// `supervisor man`: the page of `cmd`, and with `dir` one per visible
/// subcommand (`supervisor-run.1`, ...), written there.
fn man_pages(dir: Option<&std::path::Path>) -> anyhow::Result<()> {
    let mut cmd = super::Cli::command();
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
        let page = sub.clone().name(name).version(crate::VERSION);
        write(name.to_string(), render(page)?)?;
    }
    write("supervisor".to_string(), render(cmd)?)?;
    maglev_stack::output::println(&format!("wrote {}", written.join(", ")))
}
