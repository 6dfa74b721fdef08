//! `print` and `debug` in scripts go to the `log` crate at `info`, what the
//! CLI's `-v` shows (own test binary: the logger is process-global).

use std::sync::Mutex;

use log::{Level, Log, Metadata, Record};
use metatamp_script::{Limits, compile_str, sandboxed_engine};

static LINES: Mutex<Vec<(Level, String, String)>> = Mutex::new(Vec::new());

struct Capture;

impl Log for Capture {
    fn enabled(&self, _: &Metadata) -> bool {
        true
    }
    fn log(&self, r: &Record) {
        LINES
            .lock()
            .unwrap()
            .push((r.level(), r.target().to_string(), r.args().to_string()));
    }
    fn flush(&self) {}
}

static LOGGER: Capture = Capture;

#[test]
fn print_and_debug_are_logged() {
    log::set_logger(&LOGGER).unwrap();
    log::set_max_level(log::LevelFilter::Trace);
    let e = sandboxed_engine(&Limits::default(), None);
    let ast = compile_str(&e, "print(\"hello \" + 42);\ndebug(dual(1.5));", "p.rhai").unwrap();
    e.run_ast(&ast).unwrap();
    let lines = LINES.lock().unwrap();
    assert!(
        lines.contains(&(Level::Info, "metatamp::script".into(), "hello 42".into())),
        "{lines:?}"
    );
    assert!(
        lines.iter().any(|(l, t, m)| *l == Level::Info
            && t == "metatamp::script"
            && m.starts_with("p.rhai:2:1: Dual(1.5")),
        "{lines:?}"
    );
}
