//! `bench motion`'s printed report.

use super::*;

/// The report as the table `bench motion` prints.
pub fn format_report(r: &MotionBenchReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let c = &r.config;
    let count = |k: QueryClass| r.queries.queries.iter().filter(|q| q.class == k).count();
    let _ = writeln!(
        s,
        "bench motion: {} queries (feasible {}, invalid goal {}, unreachable {}, disconnected {}), seed {}, time limit {} s, resolution {}, certified tolerance {} mm; every exact path re-validated at {} rad and densely ({} mm)",
        c.queries,
        count(QueryClass::Feasible),
        count(QueryClass::InvalidGoal),
        count(QueryClass::Unreachable),
        count(QueryClass::Disconnected),
        c.seed,
        c.time_limit_s,
        c.resolution,
        c.certified_tolerance * 1000.0,
        c.resolution / REVALIDATION_REFINEMENT,
        DENSE_STEP_M * 1000.0
    );
    let w = r.summaries.iter().map(|x| x.planner.len()).max().unwrap_or(0).max(7);
    let _ = writeln!(
        s,
        "{:<w$} {:<9} {:<13} {:>5} {:>9} {:>7} {:>7} {:>9} {:>9} {:>10} {:>9}  statuses",
        "planner", "check", "class", "n", "success", "reval!", "dense!", "med ms", "p90 ms", "checks/q", "iters/q"
    );
    for x in &r.summaries {
        let st: Vec<String> = x.statuses.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(
            s,
            "{:<w$} {:<9} {:<13} {:>5} {:>8.1}% {:>7} {:>7} {:>9.2} {:>9.2} {:>10.0} {:>9.1}  {}",
            x.planner,
            x.check.to_string(),
            x.class.as_str(),
            x.queries,
            100.0 * x.success_rate,
            x.revalidation_failures,
            x.dense_failures,
            x.median_ms,
            x.p90_ms,
            x.mean_validity_checks,
            x.mean_iterations,
            st.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "(success = exact and re-validated; reval! / dense! = exact paths that failed re-validation at 1/{} of the resolution / densely; checks/q = states checked; for infeasible classes the times are times to give up)",
        REVALIDATION_REFINEMENT
    );
    for p in &r.planners {
        let feasible = |check| r.summaries.iter().find(|x| &x.planner == p && x.check == check && x.class == QueryClass::Feasible);
        if let (Some(c), Some(d)) = (feasible(MotionCheckKind::Certified), feasible(MotionCheckKind::Discrete)) {
            let mean_ms = |check| {
                let ts: Vec<f64> = r.runs.iter().filter(|x| &x.planner == p && x.check == check && x.class == QueryClass::Feasible).map(|x| x.time_ms).collect();
                ts.iter().sum::<f64>() / ts.len().max(1) as f64
            };
            let mean_cpu = |check| {
                let ts: Vec<f64> = r.runs.iter().filter(|x| &x.planner == p && x.check == check && x.class == QueryClass::Feasible).map(|x| x.cpu_ms).collect();
                ts.iter().sum::<f64>() / ts.len().max(1) as f64
            };
            let (tc, td) = (mean_ms(MotionCheckKind::Certified), mean_ms(MotionCheckKind::Discrete));
            let (cc, cd) = (mean_cpu(MotionCheckKind::Certified), mean_cpu(MotionCheckKind::Discrete));
            let _ = writeln!(
                s,
                "{p}, feasible queries: certified / discrete = {:.2}× mean time ({tc:.2} / {td:.2} ms), {:.2}× mean CPU time ({cc:.2} / {cd:.2} ms), {:.2}× checks per query, {:.2}× median time",
                tc / td,
                cc / cd,
                c.mean_validity_checks / d.mean_validity_checks,
                c.median_ms / d.median_ms
            );
        }
    }
    let _ = writeln!(
        s,
        "unreachable targets: {}/{} IK failures (no planner run), IK median {} to give up",
        r.queries.unreachable_ik_failures,
        r.queries.unreachable_ik_calls,
        r.queries.unreachable_ik_median_us.map_or("-".to_string(), |v| format!("{v:.1} µs"))
    );
    let m = &r.micro;
    let _ = writeln!(s, "micro ({} samples each):", m.samples);
    let _ = writeln!(s, "  FK (link_poses)              median {:8.3} µs  p90 {:8.3} µs", m.fk_median_us, m.fk_p90_us);
    let _ = writeln!(
        s,
        "  FK + full collision check    median {:8.3} µs  p90 {:8.3} µs  ({:.1}% of random configs valid)",
        m.collision_median_us,
        m.collision_p90_us,
        100.0 * m.collision_valid_fraction
    );
    let _ = writeln!(
        s,
        "  IK (reachable targets)       median {:8.3} µs  p90 {:8.3} µs  success {:.2}%  ({:.2} attempts, {:.1} iterations on average)",
        m.ik_median_us,
        m.ik_p90_us,
        100.0 * m.ik_success_rate,
        m.ik_mean_attempts,
        m.ik_mean_iterations
    );
    s
}

