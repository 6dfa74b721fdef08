//! The `metatamp` command line.
//!
//! One clap-derive `Cli` with global options (plugin directories, verbosity)
//! and one module per subcommand under `cli/`, each with a single `run`
//! function. Errors end here: printed as one paragraph on stderr with a
//! non-zero exit status, never as a panic.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    cli::init_logging(args.global.verbose);
    match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            // `{:#}` joins the cause chain with ": ", keeping it one paragraph.
            eprintln!("error: {}", cli::one_paragraph(&format!("{e:#}")));
            ExitCode::FAILURE
        }
    }
}
