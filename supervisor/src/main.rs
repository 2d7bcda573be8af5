//! supervisor: starts, drives and records a stack; reports its design.
//! The command line is `supervisor::cli`; this only runs it.

use clap::Parser;

fn main() {
    let cli = supervisor::cli::Cli::parse();
    maglev_stack::log::init(cli.verbose, cli.quiet);
    if let Err(e) = cli.dispatch() {
        tracing::error!("{e:#}");
        std::process::exit(maglev_stack::exit::code_of(&e));
    }
}
