//! Script errors that a person can act on: `file:line:col: what is wrong`.
//!
//! rhai reports a nested failure as a tree of `ErrorInFunctionCall` / `ErrorInModule`
//! wrappers whose outermost position is the call in the top-level script, which is
//! rarely where the mistake is. [`ScriptError`] walks to the root cause, puts *its*
//! file and position in the headline, and keeps the call sites as a chain so the
//! reader can still see how the script got there.

use std::fmt;

use rhai::{Engine, EvalAltResult, NativeCallContext, ParseError, Position};

/// The message of a script stopped because the run's time limit passed.
pub const DEADLINE_MESSAGE: &str = "script stopped: the run's time limit passed while it ran";
/// The message of a script stopped by the host (a stop request).
pub const CANCELLED_MESSAGE: &str = "script cancelled by the host (external stop request)";

/// An error raised while compiling or running a script, located in its source.
///
/// `line` and `column` are 1-based; both are 0 when rhai gave no position (for
/// example a file that could not be read).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ScriptError {
    /// Script file (or source name) where the root cause is.
    pub file: String,
    /// 1-based line of the root cause; 0 if unknown.
    pub line: usize,
    /// 1-based column of the root cause; 0 if unknown.
    pub column: usize,
    /// What went wrong, in words.
    pub message: String,
    /// Call sites from the root cause outwards (innermost first), e.g.
    /// "in `inner`, called at x.rhai:5:9"; `Display` prints one per line.
    pub chain: Vec<String>,
}

impl fmt::Display for ScriptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {}",
            location(&self.file, self.line, self.column),
            self.message
        )?;
        for link in &self.chain {
            write!(f, "\n  {link}")?;
        }
        Ok(())
    }
}

/// `file:line:col`, or just `file` when there is no position.
fn location(file: &str, line: usize, column: usize) -> String {
    if line == 0 {
        file.to_string()
    } else {
        format!("{file}:{line}:{column}")
    }
}

fn pos_location(file: &str, pos: Position) -> String {
    location(file, pos.line().unwrap_or(0), pos.position().unwrap_or(0))
}

impl ScriptError {
    /// The script was stopped from outside (the run's deadline or a stop
    /// request), not wrong: a search ends as timed out, not as an error.
    pub fn is_stop(&self) -> bool {
        self.message == DEADLINE_MESSAGE || self.message == CANCELLED_MESSAGE
    }

    /// An error at `pos` in `file` with no chain: for host code that finds a problem
    /// at a known place (inside a host function, [`NativeCallContext::call_position`] gives it).
    pub fn at(file: impl Into<String>, pos: Position, message: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            line: pos.line().unwrap_or(0),
            column: pos.position().unwrap_or(0),
            message: message.into(),
            chain: Vec::new(),
        }
    }

    /// An error about a whole file (no position), e.g. it could not be read.
    pub fn in_file(file: impl Into<String>, message: impl Into<String>) -> Self {
        Self::at(file, Position::NONE, message)
    }

    /// Converts a compile error of `file`.
    pub fn from_parse(err: &ParseError, file: &str) -> Self {
        Self::at(file, err.position(), err.err_type().to_string())
    }

    /// Converts a run-time error. `file` is the source of the AST that was running;
    /// the engine is needed to quote the limits in "limit exceeded" messages.
    pub fn from_eval(engine: &Engine, err: &EvalAltResult, file: &str) -> Self {
        let mut chain = Vec::new();
        let mut file = file.to_string();
        let mut err = err;
        // Walk the wrapper chain to the root cause, remembering each call site.
        loop {
            match err {
                EvalAltResult::ErrorInFunctionCall(name, source, inner, pos) => {
                    chain.push(format!(
                        "in `{name}`, called at {}",
                        pos_location(&file, *pos)
                    ));
                    if !source.is_empty() {
                        file = source.clone();
                    }
                    err = inner;
                }
                EvalAltResult::ErrorInModule(name, inner, pos) => {
                    chain.push(format!(
                        "in module `{name}` imported at {}",
                        pos_location(&file, *pos)
                    ));
                    // Our module resolver names modules by their resolved file path
                    // (see `engine::RootedModuleResolver`), so the inner file is `name`.
                    file = name.clone();
                    err = inner;
                }
                _ => break,
            }
        }
        // Collected outermost first; report innermost (nearest the cause) first.
        chain.reverse();
        let pos = err.position();
        Self {
            file,
            line: pos.line().unwrap_or(0),
            column: pos.position().unwrap_or(0),
            message: root_message(engine, err),
            chain,
        }
    }
}

/// The message of a root-cause error, without rhai's "(line x, position y)" suffix.
fn root_message(engine: &Engine, err: &EvalAltResult) -> String {
    match err {
        EvalAltResult::ErrorTooManyOperations(_) => format!(
            "script exceeded the operation limit ({}) — an infinite loop? \
             (domain scripts have a fixed budget per call: move heavy loops into fewer, cheaper calls)",
            engine.max_operations()
        ),
        EvalAltResult::ErrorStackOverflow(_) => format!(
            "script exceeded the call-depth limit ({} nested calls) — runaway recursion? \
             (recursion this deep is not supported in domain scripts: write it as a loop)",
            engine.max_call_levels()
        ),
        EvalAltResult::ErrorTerminated(token, _) if token.clone().into_string().is_ok_and(|s| s == crate::engine::DEADLINE_PASSED) => {
            DEADLINE_MESSAGE.to_string()
        }
        EvalAltResult::ErrorTerminated(_, _) => CANCELLED_MESSAGE.to_string(),
        EvalAltResult::ErrorDataTooLarge(what, _) => {
            format!("{what} exceeds the size limit set for scripts (see Limits)")
        }
        EvalAltResult::ErrorRuntime(value, _) => {
            // `throw "text"` and host errors: show the text without quotes.
            if let Some(s) = value.read_lock::<rhai::ImmutableString>() {
                s.to_string()
            } else {
                format!("script threw {value}")
            }
        }
        EvalAltResult::ErrorParsing(kind, _) => kind.to_string(),
        other => {
            // rhai's Display appends " (line l, position c)"; we show it up front.
            let text = other.to_string();
            let suffix = format!(" ({})", other.position());
            match text.strip_suffix(&suffix) {
                Some(t) if !other.position().is_none() => t.to_string(),
                _ => text,
            }
        }
    }
}

/// A run-time error at the position of the current host-function call, for host
/// functions registered on the engine (the message becomes the root cause).
pub fn host_error(ctx: &NativeCallContext, message: impl Into<String>) -> Box<EvalAltResult> {
    Box::new(EvalAltResult::ErrorRuntime(
        message.into().into(),
        ctx.call_position(),
    ))
}
