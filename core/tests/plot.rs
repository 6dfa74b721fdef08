//! Plots: a learning curve, an anytime curve and a histogram are written as
//! SVG and PNG; the PNG decodes to the plot size and has drawn text and
//! lines on it (not a blank page), the SVG names the series.

use std::path::Path;

use metatamp::plot::{PLOT_SIZE, PlotError, histogram, learning_curve, solve_vs_budget};

/// Decodes a PNG; returns (width, height, RGB(A) bytes, channels).
fn decode(path: &Path) -> (u32, u32, Vec<u8>, usize) {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf, info.color_type.samples())
}

/// The text of every `<text>` element of an SVG, trimmed.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text").skip(1).filter_map(|t| Some(t.split_once('>')?.1.split_once("</text>")?.0.trim().to_string())).collect()
}

/// Pixels that are neither white nor near-white.
fn ink(buf: &[u8], channels: usize) -> usize {
    buf.chunks(channels).filter(|p| p[..3].iter().any(|&c| c < 200)).count()
}

#[test]
fn learning_curve_writes_svg_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("curve");
    let series = vec![
        ("meta-learned".to_string(), (0..10).map(|i| (i as f64 * 100.0, 20.0 + 7.0 * i as f64)).collect::<Vec<_>>()),
        ("random sampler".to_string(), (0..10).map(|i| (i as f64 * 100.0, 15.0 + 2.0 * i as f64)).collect()),
    ];
    let files = learning_curve(&stem, "Solve rate while meta-training", "iterations", "solved (%)", &series).unwrap();
    assert_eq!(files.svg, dir.path().join("curve.svg"));
    let svg = std::fs::read_to_string(&files.svg).unwrap();
    assert!(svg.starts_with("<svg") || svg.contains("<svg"), "not an SVG");
    for s in ["meta-learned", "random sampler", "iterations", "Solve rate while meta-training"] {
        assert!(svg.contains(s), "SVG lacks the text {s:?}");
    }
    let (w, h, buf, ch) = decode(&files.png);
    assert_eq!((w, h), PLOT_SIZE);
    // Axes, two lines, a legend and text: well over a thousand dark pixels.
    let n = ink(&buf, ch);
    assert!(n > 3000, "only {n} drawn pixels in the PNG");
    // The title's glyphs are drawn (the font works): the caption band at the
    // top centre has ink.
    let band = (10..45).flat_map(|y| (300..660).map(move |x| (y, x))).filter(|&(y, x)| {
        let i = (y * w as usize + x) * ch;
        buf[i..i + 3].iter().any(|&c| c < 128)
    });
    assert!(band.count() > 200, "no title text in the PNG");
}

#[test]
fn anytime_curve_and_histogram() {
    let dir = tempfile::tempdir().unwrap();
    let series = vec![("handcrafted".to_string(), vec![(10.0, 5.0), (20.0, 35.0), (50.0, 80.0), (100.0, 95.0)])];
    let f = solve_vs_budget(&dir.path().join("anytime"), "Solved vs search effort", "search effort", &series).unwrap();
    let (w, h, _, _) = decode(&f.png);
    assert_eq!((w, h), PLOT_SIZE);
    let svg = std::fs::read_to_string(&f.svg).unwrap();
    // Integer ticks on the count axis: "100" but no "12.5"-style labels.
    let texts = svg_texts(&svg);
    assert!(texts.iter().any(|t| t == "100"), "no 100% tick in {texts:?}");
    assert!(texts.iter().any(|t| t == "handcrafted"));
    let effort: Vec<f64> = [3, 5, 5, 6, 9, 12, 12, 12, 30, 31].iter().map(|&x| x as f64).collect();
    let f = histogram(&dir.path().join("effort"), "Search effort", "skeletons + candidates", &effort, 10).unwrap();
    let (w, h, buf, ch) = decode(&f.png);
    assert_eq!((w, h), PLOT_SIZE);
    assert!(ink(&buf, ch) > 3000);
    let svg = std::fs::read_to_string(&f.svg).unwrap();
    let texts = svg_texts(&svg);
    let numeric: Vec<&String> = texts.iter().filter(|t| t.parse::<f64>().is_ok()).collect();
    assert!(numeric.len() >= 6, "too few tick labels: {texts:?}");
    assert!(numeric.iter().all(|t| !t.contains('.')), "fractional tick labels on a count axis: {numeric:?}");
}

#[test]
fn no_data_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let e = learning_curve(&dir.path().join("x"), "empty", "x", "y", &[("a".into(), vec![(f64::NAN, 1.0)])]).unwrap_err();
    assert!(matches!(e, PlotError::NoData { .. }), "{e}");
    assert!(e.to_string().contains("empty"));
    let e = histogram(&dir.path().join("h"), "h", "x", &[], 5).unwrap_err();
    assert!(matches!(e, PlotError::NoData { .. }));
    let e = learning_curve(&dir.path().join("missing/dir/x"), "t", "x", "y", &[("a".into(), vec![(0.0, 1.0), (1.0, 2.0)])]).unwrap_err();
    assert!(matches!(e, PlotError::Draw { .. }), "{e}");
}


/// scripts/figures.rhai redraws the results' figures from the committed
/// data alone (no training): every figure as SVG and PNG, the 95 %
/// intervals drawn (bands are `<polygon>`s), and the counts it drew match
/// the committed reports.
#[test]
fn figures_script_redraws_from_committed_data() {
    use metatamp::experiment::{ExperimentContext, ScriptArgs, run_script};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = tempfile::tempdir().unwrap();
    let exp = ExperimentContext { profile: "quick".into(), out_dir: out.path().to_path_buf(), plugin_dirs: vec![], seed: 0, quiet: true, executor: Default::default(), args: ScriptArgs::parse(&["data=".to_string() + root.join("docs/data/issue14").to_str().unwrap()]).unwrap() };
    run_script(&root.join("scripts/figures.rhai"), exp).unwrap();
    for fig in ["fig2_ad3", "fig3_left", "effort_fresh8", "fig2_all", "fig3_right"] {
        let (w, h, buf, ch) = decode(&out.path().join(format!("img/{fig}.png")));
        assert_eq!((w, h), PLOT_SIZE);
        assert!(ink(&buf, ch) > 3000, "{fig}: blank PNG");
        let svg = std::fs::read_to_string(out.path().join(format!("img/{fig}.svg"))).unwrap();
        assert!(svg.contains("<polygon"), "{fig}: no band or mean marker drawn");
    }
    let csv = |name: &str| std::fs::read_to_string(out.path().join(format!("data/issue20/{name}.csv"))).unwrap();
    // Figure 2: the pooled curve's last point, 30 problems per seed.
    assert!(csv("fig2_ad3").contains("AD 3 seeds pooled,15000,74,90,82.2,"), "{}", csv("fig2_ad3"));
    // Figure 3 right: all six training tasks, on the 300 fresh problems.
    assert!(csv("fig3_right").contains("AD, fresh problems (seed 9, 300),6,237,300,79.0,"), "{}", csv("fig3_right"));
    // Every run's Figure 2: the fourth seed's last point, 75 problems.
    assert!(csv("fig2_all").contains("AD, 3 objects, seed 3 (75 problems per point),10000,47,75,62.7,"), "{}", csv("fig2_all"));
    // Figure 3 left: the pooled point at 10 batches is Table 1's row (319 of 450).
    assert!(csv("fig3_left").contains("meta-trained AD (3 seeds pooled),10,319,450,70.9,"), "{}", csv("fig3_left"));
    // Effort: hand-crafted's mean over its 150 problems is the table's 25.1.
    assert!(csv("effort_fresh8").contains("hand-crafted,150,all,150,15.0,16.0,45.0,13.0,45.0,25.1"), "{}", csv("effort_fresh8"));
}

/// The script side of intervals and box plots: `[x, y, lo, hi]` points,
/// series options, ordered series lists and `plot_box`, and their mistakes
/// named.
#[test]
fn script_intervals_and_box_plots() {
    use metatamp::experiment::{ExperimentContext, ScriptArgs, run_script};
    let run = |src: &str| {
        let dir = tempfile::tempdir().unwrap();
        let script = dir.path().join("f.rhai");
        std::fs::write(&script, src).unwrap();
        let exp = ExperimentContext { profile: "quick".into(), out_dir: dir.path().join("out"), plugin_dirs: vec![], seed: 0, quiet: true, executor: Default::default(), args: ScriptArgs::parse::<&str>(&[]).unwrap() };
        (run_script(&script, exp).map_err(|e| e.to_string()), dir)
    };
    let (r, dir) = run(r#"
        let w = wilson(15, 30);
        if w[0] < 33.0 || w[0] > 33.3 || w[1] < 66.7 || w[1] > 67.0 { throw `wilson(15, 30) = ${w}`; }
        plot_percent("ci", "t\nsub", "x", "y", [
            ["b", #{ points: [[0, 10.0, 5.0, 20.0], [1, 30.0, 20.0, 40.0]], style: "bars", width: 1 }],
            ["a", [[0, 20.0, 10.0, 30.0], [1, 40.0, 30.0, 50.0]]],
            ["base", #{ points: [[0, 50.0], [1, 50.0]], dashed: true }],
        ]);
        plot_box("box", "effort", "effort", ["solved", "all"], [["x", [[1, 2, 3], [1, 2, 3, 45]]], ["y", [[], [4, 5]]]]);
        let b = box_stats([1, 2, 3, 4, 5]);
        if b.median != 3.0 || b.n != 5 { throw `box_stats: ${b}`; }
    "#);
    r.unwrap();
    for f in ["ci.svg", "ci.png", "box.svg", "box.png"] {
        assert!(dir.path().join("out").join(f).exists(), "{f} not written");
    }
    let svg = std::fs::read_to_string(dir.path().join("out/ci.svg")).unwrap();
    assert!(svg.contains("<polygon") && svg.contains("sub"), "no band or subtitle");
    let (r, _d) = run(r#"plot_percent("x", "t", "x", "y", #{ a: [[0, 1.0, 0.0, 2.0], [1, 2.0]] });"#);
    assert!(r.as_ref().unwrap_err().contains("every point or none has an interval"), "{r:?}");
    let (r, _d) = run(r#"plot_percent("x", "t", "x", "y", #{ a: #{ points: [[0, 1.0]], style: "ribbon" } });"#);
    assert!(r.as_ref().unwrap_err().contains("style must be"), "{r:?}");
    let (r, _d) = run(r#"plot_box("x", "t", "y", ["one"], [["g", [[1.0], [2.0]]]]);"#);
    assert!(r.as_ref().unwrap_err().contains("2 boxes for 1 keys"), "{r:?}");
}
