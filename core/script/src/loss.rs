//! Evaluating a script-written loss with its exact gradient.
//!
//! The loss is a script function `fn name(theta, ...)` whose first argument is θ as
//! an array of [`Dual`]s seeded with the unit tangents; it returns a float or a
//! `Dual`. A loss is a non-negative finite number by contract, so NaN, ±∞,
//! negative values and integers (no slope; usually `1` for `1.0 + …`) are
//! reported as errors at the function's position instead of silently steering
//! an optimiser.

use rhai::{AST, CallFnOptions, Dynamic, Engine, EvalAltResult, FuncArgs, Position, Scope};

use crate::ScriptError;
use crate::dual::{Dual, seed_duals};

/// Position of the body of script function `name` taking `arity` parameters
/// (`file:line:col` of a script function in errors about what it returned).
pub fn fn_position(ast: &AST, name: &str, arity: usize) -> Option<Position> {
    ast.iter_fn_def()
        .find(|f| f.name == name && f.params.len() == arity)
        .map(|f| f.body.start_position())
}

/// Calls script function `fn_name(theta, args...)` in `ast` with θ seeded as duals
/// and returns the loss value and its gradient (length `theta.len()`).
///
/// `args` are passed after θ (a tuple, `Vec<Dynamic>`, or `()`). The AST's top-level
/// statements are not re-run (speed, and no side effects per call), so a loss sees
/// only its arguments — rhai functions cannot read top-level `let`/`const` without
/// that: pass constants as arguments or write them as functions (`fn lip_r() { 0.04 }`).
pub fn eval_loss(
    engine: &Engine,
    ast: &AST,
    fn_name: &str,
    args: impl FuncArgs,
    theta: &[f64],
) -> Result<(f64, Vec<f64>), ScriptError> {
    let file = ast.source().unwrap_or("<script>");
    let seeds = seed_duals(theta)
        .map_err(|e| ScriptError::in_file(file, format!("loss `{fn_name}`: {e}")))?;
    let theta_arr: rhai::Array = seeds.into_iter().map(Dynamic::from).collect();

    // θ first, then the caller's arguments (the count names the arity in errors).
    let mut argv: Vec<Dynamic> = Vec::with_capacity(4);
    argv.push(Dynamic::from_array(theta_arr));
    args.parse(&mut argv);
    let arity = argv.len();

    let mut scope = Scope::new();
    let options = CallFnOptions::new().eval_ast(false).rewind_scope(true);
    let result: Dynamic = engine
        .call_fn_with_options(options, &mut scope, ast, fn_name, argv)
        .map_err(|e| match *e {
            // The loss itself is missing (not a function it calls): say what exists.
            EvalAltResult::ErrorFunctionNotFound(ref sig, _) if sig == fn_name =>
            {
                let defined: Vec<String> = ast
                    .iter_fn_def()
                    .filter(|f| f.name == fn_name)
                    .map(|f| format!("{} parameters", f.params.len()))
                    .collect();
                let found = if defined.is_empty() {
                    "no function of that name is defined".to_string()
                } else {
                    format!("it is defined with {}", defined.join(", "))
                };
                ScriptError::in_file(
                    file,
                    format!(
                        "loss `{fn_name}` with {arity} parameters (θ and {} arguments) is not defined: {found}",
                        arity - 1
                    ),
                )
            }
            _ => ScriptError::from_eval(engine, &e, file),
        })?;

    // Looked up only on failure: the happy path pays nothing for the message.
    let bad = |what: String| {
        let pos = fn_position(ast, fn_name, arity).unwrap_or(Position::NONE);
        ScriptError::at(file, pos, format!("loss `{fn_name}` {what}"))
    };
    let (v, grad) = if let Some(d) = result.read_lock::<Dual>() {
        // A dual built only from constants has n = 0: its missing slots are zeros.
        let mut g = vec![0.0; theta.len()];
        let k = d.grad().len().min(theta.len());
        g[..k].copy_from_slice(&d.grad()[..k]);
        (d.v, g)
    } else if let Ok(f) = result.as_float() {
        (f, vec![0.0; theta.len()])
    } else if let Ok(i) = result.as_int() {
        // An integer cannot carry a slope, and a loss is a measure in
        // floats: `1` where `1.0 + distance` was meant is the constant band
        // the learners cannot descend. Refused, not converted.
        return Err(bad(format!(
            "returned the integer {i}: a loss is a float or a dual (write {i}.0, or a term with a slope in θ)"
        )));
    } else {
        return Err(bad(format!(
            "must return a number or a Dual, but returned {}",
            engine.map_type_name(result.type_name())
        )));
    };
    if v.is_nan() {
        return Err(bad("returned NaN".into()));
    }
    if v.is_infinite() {
        return Err(bad(format!("returned {v}")));
    }
    if v < 0.0 {
        return Err(bad(format!(
            "returned {v}, but losses must be ≥ 0 (square it or use relu/hinge)"
        )));
    }
    if let Some(i) = grad.iter().position(|g| !g.is_finite()) {
        return Err(bad(format!(
            "has a non-finite gradient (∂/∂θ[{i}] = {}) at value {v}",
            grad[i]
        )));
    }
    Ok((v, grad))
}
