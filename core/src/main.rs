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
    // Like other Unix tools, end quietly when the reader of our output goes
    // away (`metatamp plugins | head`) instead of panicking on a broken pipe.
    // SAFETY: called once at start-up, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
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
