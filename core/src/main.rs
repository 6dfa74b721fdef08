//! The `metatamp` command line.
//!
//! One clap-derive `Cli` with global options (plugin directories, verbosity)
//! and one module per subcommand under `cli/`, each with a single `run`
//! function. Errors end here: printed as one paragraph on stderr with a
//! non-zero exit status, never as a panic.

mod cli;

use std::process::ExitCode;

use clap::Parser;

/// The system allocator, counting allocations for `metatamp bench learn`
/// ([`metatamp_world::profile::ALLOCATIONS`]; one relaxed atomic add each).
struct Counting;

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        metatamp_world::profile::ALLOCATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        metatamp_world::profile::ALLOCATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        unsafe { std::alloc::System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        metatamp_world::profile::ALLOCATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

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
            eprintln!("error: {}", cli::one_paragraph(&cli::error_chain(&e)));
            ExitCode::FAILURE
        }
    }
}
