//! The experiment API's outputs: files, plots, statistics and tables.

use super::*;

/// Named lines of `(x, y)` points, as the plot functions take them.
pub(super) type Series = Vec<(String, Vec<(f64, f64)>)>;


pub(super) fn series_arg(ctx: &NativeCallContext, m: &Map) -> HostResult<Series> {
    let mut out = Vec::new();
    for (name, pts) in m {
        let pts = pts.clone().try_cast::<Array>().ok_or_else(|| host_error(ctx, format!("series `{name}` must be an array of [x, y] pairs")))?;
        let mut v = Vec::with_capacity(pts.len());
        for p in pts {
            let p = p.try_cast::<Array>().filter(|p| p.len() == 2).ok_or_else(|| host_error(ctx, format!("series `{name}`: each point must be [x, y]")))?;
            let num = |d: &Dynamic| d.as_float().ok().or_else(|| d.as_int().ok().map(|i| i as f64));
            match (num(&p[0]), num(&p[1])) {
                (Some(x), Some(y)) => v.push((x, y)),
                _ => return Err(host_error(ctx, format!("series `{name}`: points must be numbers"))),
            }
        }
        out.push((name.to_string(), v));
    }
    Ok(out)
}


pub(super) fn num(d: &Dynamic) -> Option<f64> {
    d.as_float().ok().or_else(|| d.as_int().ok().map(|i| i as f64))
}


/// A curve for `plot_percent`: an array of points `[x, y]` or `[x, y, lo,
/// hi]` (an interval at each point), or a map `#{ points, style: "band" |
/// "bars", dashed, width }`.
pub(super) fn curve_arg(ctx: &NativeCallContext, name: &str, v: &Dynamic) -> HostResult<crate::plot::Curve> {
    use crate::plot::{Curve, IntervalStyle};
    let (pts, opts) = match v.clone().try_cast::<Map>() {
        Some(m) => (m.get("points").cloned().ok_or_else(|| host_error(ctx, format!("series `{name}`: a map needs `points`")))?, Some(m)),
        None => (v.clone(), None),
    };
    let pts = pts.try_cast::<Array>().ok_or_else(|| host_error(ctx, format!("series `{name}` must be an array of [x, y] or [x, y, lo, hi] points")))?;
    let (mut points, mut intervals) = (Vec::with_capacity(pts.len()), Vec::new());
    for p in pts {
        let p = p.try_cast::<Array>().filter(|p| p.len() == 2 || p.len() == 4).ok_or_else(|| host_error(ctx, format!("series `{name}`: each point must be [x, y] or [x, y, lo, hi]")))?;
        let xs: Vec<f64> = p.iter().filter_map(num).collect();
        if xs.len() != p.len() {
            return Err(host_error(ctx, format!("series `{name}`: points must be numbers")));
        }
        points.push((xs[0], xs[1]));
        if xs.len() == 4 {
            intervals.push((xs[2], xs[3]));
        }
    }
    if !intervals.is_empty() && intervals.len() != points.len() {
        return Err(host_error(ctx, format!("series `{name}`: every point or none has an interval ([x, y, lo, hi])")));
    }
    let mut c = Curve::new(name, points);
    let mut style = IntervalStyle::Band;
    if let Some(m) = opts {
        for (k, v) in &m {
            match k.as_str() {
                "points" => {}
                "style" => {
                    style = match v.to_string().as_str() {
                        "band" => IntervalStyle::Band,
                        "bars" => IntervalStyle::Bars,
                        other => return Err(host_error(ctx, format!("series `{name}`: style must be \"band\" or \"bars\", got \"{other}\""))),
                    }
                }
                "dashed" => c.dashed = v.as_bool().map_err(|_| host_error(ctx, format!("series `{name}`: dashed must be true or false")))?,
                "width" => c.width = v.as_int().map_err(|_| host_error(ctx, format!("series `{name}`: width must be an integer")))?.clamp(1, 12) as u32,
                other => return Err(host_error(ctx, format!("series `{name}`: unknown option `{other}` (points, style, dashed, width)"))),
            }
        }
    }
    Ok(c.with_intervals(intervals, style))
}


/// A CSV text with a header line as an array of maps, one per row (header
/// → cell; cells that parse as numbers are numbers). No quoting.
pub(super) fn read_csv(text: &str) -> Result<Array, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines.next().ok_or("no header line")?.split(',').map(str::trim).collect();
    let mut rows = Array::new();
    for (i, l) in lines.enumerate() {
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != header.len() {
            return Err(format!("row {} has {} cells, the header {}", i + 2, cells.len(), header.len()));
        }
        let mut m = Map::new();
        for (h, c) in header.iter().zip(cells) {
            let v = if let Ok(i) = c.parse::<INT>() {
                Dynamic::from_int(i)
            } else if let Ok(x) = c.parse::<FLOAT>() {
                Dynamic::from_float(x)
            } else {
                Dynamic::from(c.to_string())
            };
            m.insert((*h).into(), v);
        }
        rows.push(Dynamic::from_map(m));
    }
    Ok(rows)
}


/// Registers the output functions: files, plots, statistics, tables and
/// plan pages.
pub(super) fn register(engine: &mut Engine, exp: &Arc<ExperimentContext>) {
    let e = exp.clone();
    engine.register_fn("write_text", move |ctx: NativeCallContext, name: &str, text: &str| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let p = out_path(&ctx, &e, name)?;
        write_atomic(&p, text.as_bytes()).map_err(|err| host_error(&ctx, format!("cannot write {}: {err}", p.display())))?;
        log::info!("wrote {}", p.display());
        Ok(())
    });
    let e = exp.clone();
    engine.register_fn("write_json", move |ctx: NativeCallContext, name: &str, v: Dynamic| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let p = out_path(&ctx, &e, name)?;
        let text = serde_json::to_string_pretty(&to_json(&v)).map_err(|err| host_error(&ctx, err.to_string()))?;
        write_atomic(&p, text.as_bytes()).map_err(|err| host_error(&ctx, format!("cannot write {}: {err}", p.display())))?;
        Ok(())
    });
    let e = exp.clone();
    engine.register_fn("plan_view", move |ctx: NativeCallContext, d: &mut DomainHandle, m: Map, name: &str| -> HostResult<Map> {
        if e.executor.suppressed() {
            let mut r = Map::new();
            r.insert("solved".into(), Dynamic::FALSE);
            r.insert("bytes".into(), Dynamic::from_int(0));
            r.insert("steps".into(), Dynamic::from_int(0));
            return Ok(r);
        }
        run_plan_view(&ctx, &e, d, &m, name)
    });
    let e = exp.clone();
    engine.register_fn("plot_curve", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, yl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::learning_curve(&stem, title, xl, yl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_budget", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::solve_vs_budget(&stem, title, xl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_percent", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, yl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let curves = series.iter().map(|(n, v)| curve_arg(&ctx, n, v)).collect::<HostResult<Vec<_>>>()?;
        crate::plot::percent_curves(&stem, title, xl, yl, &curves).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_percent", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, yl: &str, series: Array| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let mut curves = Vec::with_capacity(series.len());
        for entry in series {
            let pair = entry.try_cast::<Array>().filter(|p| p.len() == 2).ok_or_else(|| host_error(&ctx, "plot_percent: an ordered series list holds [name, points] pairs"))?;
            curves.push(curve_arg(&ctx, &pair[0].to_string(), &pair[1])?);
        }
        crate::plot::percent_curves(&stem, title, xl, yl, &curves).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_box", move |ctx: NativeCallContext, name: &str, title: &str, yl: &str, keys: Array, groups: Array| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let keys: Vec<String> = keys.iter().map(|k| k.to_string()).collect();
        let mut gs = Vec::with_capacity(groups.len());
        for g in groups {
            let g = g.try_cast::<Array>().filter(|g| g.len() == 2).ok_or_else(|| host_error(&ctx, "plot_box: each group is [label, [values of key 1, values of key 2, ..]]"))?;
            let boxes = g[1].clone().try_cast::<Array>().ok_or_else(|| host_error(&ctx, "plot_box: a group's boxes must be an array of arrays of numbers"))?;
            let boxes = boxes
                .into_iter()
                .map(|b| b.try_cast::<Array>().map(|b| b.iter().filter_map(num).collect::<Vec<f64>>()).ok_or_else(|| host_error(&ctx, "plot_box: each box must be an array of numbers")))
                .collect::<HostResult<Vec<_>>>()?;
            gs.push(crate::plot::BoxGroup { label: g[0].to_string(), boxes });
        }
        crate::plot::box_plot(&stem, title, yl, &keys, &gs).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    engine.register_fn("wilson", |k: INT, n: INT| -> Array {
        let (lo, hi) = crate::plot::wilson_interval(k.max(0) as u64, n.max(0) as u64, crate::plot::Z95);
        vec![Dynamic::from_float(100.0 * lo), Dynamic::from_float(100.0 * hi)]
    });
    engine.register_fn("box_stats", |values: Array| -> Dynamic {
        let v: Vec<f64> = values.iter().filter_map(num).collect();
        match crate::plot::box_stats(&v) {
            None => Dynamic::UNIT,
            Some(b) => {
                let mut m = Map::new();
                m.insert("n".into(), Dynamic::from_int(b.n as INT));
                for (k, x) in [("q1", b.q1), ("median", b.median), ("q3", b.q3), ("low", b.low), ("high", b.high), ("mean", b.mean)] {
                    m.insert(k.into(), Dynamic::from_float(x));
                }
                m.insert("outliers".into(), Dynamic::from_array(b.outliers.iter().map(|&x| Dynamic::from_float(x)).collect()));
                Dynamic::from_map(m)
            }
        }
    });
    engine.register_fn("read_json", |ctx: NativeCallContext, path: &str| -> HostResult<Dynamic> {
        let text = std::fs::read_to_string(path).map_err(|err| host_error(&ctx, format!("cannot read {path}: {err}")))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|err| host_error(&ctx, format!("{path} is not JSON: {err}")))?;
        crate::units::decode(&v, &mut |_| Err(host_error(&ctx, format!("{path}: read_json does not load specializers"))))
    });
    engine.register_fn("read_csv", |ctx: NativeCallContext, path: &str| -> HostResult<Array> {
        let text = std::fs::read_to_string(path).map_err(|err| host_error(&ctx, format!("cannot read {path}: {err}")))?;
        read_csv(&text).map_err(|err| host_error(&ctx, format!("{path}: {err}")))
    });
    let e = exp.clone();
    engine.register_fn("plot_budget_log", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, series: Map| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        crate::plot::solve_vs_budget_log(&stem, title, xl, &series_arg(&ctx, &series)?).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    let e = exp.clone();
    engine.register_fn("plot_histogram", move |ctx: NativeCallContext, name: &str, title: &str, xl: &str, values: Array, bins: INT| -> HostResult<()> {
        if e.executor.suppressed() {
            return Ok(());
        }
        let stem = out_path(&ctx, &e, name)?;
        let v: Vec<f64> = values.iter().filter_map(|d| d.as_float().ok().or_else(|| d.as_int().ok().map(|i| i as f64))).collect();
        crate::plot::histogram(&stem, title, xl, &v, bins.clamp(1, 1000) as usize).map(|_| ()).map_err(|err| host_error(&ctx, err.to_string()))
    });
    engine.register_fn("fmt", |x: FLOAT, decimals: INT| format!("{x:.*}", decimals.clamp(0, 12) as usize));
    engine.register_fn("fmt", |x: INT, _decimals: INT| x.to_string());
    engine.register_fn("table_md", |ctx: NativeCallContext, headers: Array, rows: Array| -> HostResult<String> {
        let cell = |v: &Dynamic| -> String {
            if let Ok(x) = v.as_float() { format!("{x:.1}") } else { v.to_string() }
        };
        let h: Vec<String> = headers.iter().map(cell).collect();
        let mut s = format!("| {} |\n|{}|\n", h.join(" | "), h.iter().map(|_| "---").collect::<Vec<_>>().join("|"));
        for r in rows {
            let r = r.try_cast::<Array>().ok_or_else(|| host_error(&ctx, "table_md: each row must be an array"))?;
            if r.len() != h.len() {
                return Err(host_error(&ctx, format!("table_md: a row has {} cells, the header {}", r.len(), h.len())));
            }
            s.push_str(&format!("| {} |\n", r.iter().map(cell).collect::<Vec<_>>().join(" | ")));
        }
        Ok(s)
    });
}
