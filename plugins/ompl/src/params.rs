//! Parameters the plugin itself interprets (as opposed to the OMPL planner's
//! own ParamSet, which the shim forwards to `planner->params()`).

use metatamp_plugin_api::PlannerParams;

use crate::OmplError;

/// `(name, doc)` of every plugin-level parameter, for errors and describe().
pub const PLUGIN_PARAMS: &[(&str, &str)] = &[
    (
        "simplify",
        "true|false (default false): run OMPL's PathSimplifier on exact paths; every shortcut is checked with the core's check_motion",
    ),
    ("simplify_time", "seconds (default 0.5): time limit for simplification (also bounded by the solve's time limit)"),
    (
        "restarts",
        "integer: restart allotment used when the solve's termination gives none; when exhausted the result is `infeasible` (the paper's crude infeasibility test)",
    ),
    (
        "attempt_time",
        "seconds: time limit of each solve attempt (default: the remaining time divided by the remaining attempts, or all of it)",
    ),
    ("attempt_iterations", "integer: iteration allotment per attempt used when the solve's termination gives none"),
    (
        "default_time",
        "seconds (default 10): time limit used only when the termination sets no time limit, no restart allotment and no stop flag, so that a solve always ends",
    ),
    (
        "optimize",
        "true|false (default false): let optimising planners (RRTstar, PRMstar, LazyPRMstar) improve their path until the attempt ends instead of stopping at the first solution",
    ),
];

/// Values of the plugin-level parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct PluginParams {
    pub simplify: bool,
    pub simplify_time: f64,
    pub restarts: Option<u64>,
    pub attempt_time: Option<f64>,
    pub attempt_iterations: Option<u64>,
    pub default_time: f64,
    pub optimize: bool,
}

impl Default for PluginParams {
    fn default() -> Self {
        Self {
            simplify: false,
            simplify_time: 0.5,
            restarts: None,
            attempt_time: None,
            attempt_iterations: None,
            default_time: 10.0,
            optimize: false,
        }
    }
}

#[cfg_attr(not(metatamp_ompl), allow(dead_code))] // only the OMPL planner routes keys
pub fn is_plugin_param(name: &str) -> bool {
    PLUGIN_PARAMS.iter().any(|(n, _)| *n == name)
}

impl PluginParams {
    /// Reads the plugin-level keys of `params`; other keys are ignored here
    /// (they belong to the OMPL planner).
    pub fn from_params(planner: &str, params: &PlannerParams) -> Result<Self, OmplError> {
        let bad = |e: String| OmplError::BadValue { planner: planner.to_string(), message: e };
        let d = Self::default();
        let simplify = params.parse_bool(planner, "simplify", d.simplify).map_err(bad)?;
        let optimize = params.parse_bool(planner, "optimize", d.optimize).map_err(bad)?;
        let simplify_time = positive(planner, params, "simplify_time")?.unwrap_or(d.simplify_time);
        let default_time = positive(planner, params, "default_time")?.unwrap_or(d.default_time);
        let attempt_time = positive(planner, params, "attempt_time")?;
        let restarts = count(planner, params, "restarts")?;
        let attempt_iterations = count(planner, params, "attempt_iterations")?;
        if attempt_iterations == Some(0) {
            return Err(bad(format!("parameter `attempt_iterations` of planner `{planner}` must be at least 1")));
        }
        Ok(Self { simplify, simplify_time, restarts, attempt_time, attempt_iterations, default_time, optimize })
    }
}

fn positive(planner: &str, params: &PlannerParams, key: &str) -> Result<Option<f64>, OmplError> {
    let Some(v) = params.get(key) else { return Ok(None) };
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(Some(x)),
        _ => Err(OmplError::BadValue {
            planner: planner.to_string(),
            message: format!("parameter `{key}` of planner `{planner}` must be a positive number of seconds, got `{v}`"),
        }),
    }
}

fn count(planner: &str, params: &PlannerParams, key: &str) -> Result<Option<u64>, OmplError> {
    let Some(v) = params.get(key) else { return Ok(None) };
    v.parse::<u64>().map(Some).map_err(|_| OmplError::BadValue {
        planner: planner.to_string(),
        message: format!("parameter `{key}` of planner `{planner}` must be a non-negative integer, got `{v}`"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plugin_params_parse_and_reject_bad_values() {
        let p = PlannerParams::parse("simplify=true,restarts=3,attempt_time=0.2,range=0.3").unwrap();
        let pp = PluginParams::from_params("ompl:RRT", &p).unwrap();
        assert!(pp.simplify);
        assert_eq!(pp.restarts, Some(3));
        assert_eq!(pp.attempt_time, Some(0.2));
        assert!(!pp.optimize);

        for bad in ["simplify=maybe", "restarts=-1", "attempt_time=0", "default_time=nan", "attempt_iterations=0"] {
            let p = PlannerParams::parse(bad).unwrap();
            let e = PluginParams::from_params("ompl:RRT", &p).unwrap_err().to_string();
            let key = bad.split('=').next().unwrap();
            assert!(e.contains(key), "{bad}: {e}");
        }
    }
}
