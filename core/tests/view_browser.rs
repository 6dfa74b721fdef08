//! The plan page in a real browser: headless Debian chromium (software WebGL)
//! renders a 5-object plan at two times; the page reports no error, the two
//! screenshots differ around where the gripper was at each time (projected
//! with the page's own camera), and a failed attempt is drawn in red. The
//! page's DOM lists every body in its body tree, every kind of failed attempt
//! on the timeline with "K of N shown", and without WebGL the page still
//! lists the steps and the failures as text.
//!
//! `METATAMP_KEEP_SCREENSHOTS=DIR` also writes the pages and the screenshots
//! of docs/img/viewer_*.png there (tools/viewer_screenshots.sh).
//!
//! Needs `chromium` (or `$METATAMP_CHROMIUM`). Without it the test prints a
//! SKIP notice, unless a browser is required (`METATAMP_REQUIRE_BROWSER=1`, as
//! CI sets, or `tools/setup.sh` recorded chromium: `metatamp_plugin_api::setup`),
//! where it fails.

mod view_support;

use std::path::{Path, PathBuf};
use std::process::Command;

use metatamp::view::write_plan_html;
use nalgebra::{Matrix4, Point3, Vector3};
use serde_json::Value;
use view_support::*;

const WINDOW: (usize, usize) = (1280, 800);
/// The page's layout (viewer.css): a 340 px side panel, a 44 px time bar.
const CANVAS: (usize, usize) = (WINDOW.0 - 340, WINDOW.1 - 44);

fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("METATAMP_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        for dir in std::env::split_paths(&path) {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

/// Runs chromium headless on `url` with `mode` (`--screenshot=FILE` or
/// `--dump-dom`); returns stdout.
fn run_chromium(bin: &Path, profile: &Path, url: &str, mode: &str) -> String {
    run_chromium_with(bin, profile, url, mode, &[])
}

fn run_chromium_with(bin: &Path, profile: &Path, url: &str, mode: &str, extra: &[&str]) -> String {
    let out = Command::new(bin)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-unsafe-swiftshader",
        ])
        .args(extra)
        .arg(format!("--user-data-dir={}", profile.display()))
        .args([&format!("--window-size={},{}", WINDOW.0, WINDOW.1), "--hide-scrollbars", "--virtual-time-budget=3000", mode, url])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", bin.display()));
    assert!(out.status.success(), "chromium failed on {url}: {}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// RGB pixels of a PNG, row-major.
fn rgb(path: &Path) -> (usize, usize, Vec<[u8; 3]>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("no screenshot {}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    assert!(ch >= 3, "screenshot is not RGB(A)");
    let px = buf[..info.buffer_size()].chunks(ch).map(|p| [p[0], p[1], p[2]]).collect();
    (info.width as usize, info.height as usize, px)
}

/// Pixel coordinates of a world point with the page's default camera
/// (viewer.js: orbit at yaw/pitch/distance about the centre, fovy 0.7).
fn project(data: &Value, p: Point3<f64>) -> (f64, f64) {
    let v = &data["view"];
    let c: Vec<f64> = v["center"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let (yaw, pitch, dist) = (v["yaw"].as_f64().unwrap(), v["pitch"].as_f64().unwrap(), v["distance"].as_f64().unwrap());
    let center = Point3::new(c[0], c[1], c[2]);
    let eye = center + dist * Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
    let view = Matrix4::look_at_rh(&eye, &center, &Vector3::z());
    let proj = Matrix4::new_perspective(CANVAS.0 as f64 / CANVAS.1 as f64, 0.7, 0.05, 60.0);
    let ndc = (proj * view).transform_point(&p);
    ((ndc.x + 1.0) / 2.0 * CANVAS.0 as f64, (1.0 - ndc.y) / 2.0 * CANVAS.1 as f64)
}

/// The page's `#status` element as serialised in the DOM dump.
fn status_of(dom: &str) -> String {
    dom.split(r#"<span id="status""#).nth(1).map_or("no #status element".into(), |s| s.chars().take(300).collect())
}

/// A search that fails in every way: the random sampler (3 samples per
/// node) with a motion planner allowed 1 restart of 8 extensions, 10 s.
fn solve_failing(d: &metatamp_tamp::Domain, n: usize, seed: u64) -> (metatamp_tamp::Problem, metatamp_tamp::SearchOutcome) {
    use metatamp_tamp::{RandomSampler, SearchConfig, Searcher, generate};
    let p = generate(d, "eval_mix_all", n, seed).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = metatamp_rrt_connect::RrtConnect::new(seed);
    let mut strategy = RandomSampler::new(3, seed);
    let config = SearchConfig { timeout: std::time::Duration::from_secs(10), motion_restarts: 1, motion_iterations: 8, seed, record_attempt_states: true, ..SearchConfig::default() };
    let mut s = Searcher { domain: d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    let out = s.run().unwrap_or_else(|e| panic!("{e}"));
    (p, out)
}

fn differs(a: [u8; 3], b: [u8; 3]) -> bool {
    a.iter().zip(&b).any(|(x, y)| x.abs_diff(*y) > 24)
}

#[test]
fn plan_page_renders_in_headless_chromium() {
    let Some(bin) = chromium() else {
        if let Some(why) = metatamp_plugin_api::setup::required("browser") {
            panic!("a browser is required ({why}) but no chromium on PATH: install it with `bash tools/setup.sh` (apt package `chromium`) or point METATAMP_CHROMIUM at a Chromium binary");
        }
        // Straight to stderr, past the test harness's capture, so the skip shows.
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), "SKIP plan_page_renders_in_headless_chromium: no chromium on PATH (`bash tools/setup.sh` installs it and makes this a failure from then on; or set METATAMP_REQUIRE_BROWSER=1)");
        return;
    };
    let d = domain();
    let (p, out) = solve(&d, 5, 2);
    let plan = out.plan.as_ref().expect("eval_mix_all, 5 objects, seed 2 is solved");
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("plan.html");
    let st = write_plan_html(&page, &d, &p, Some(plan), Some(&out.attempts), "browser test").unwrap();
    eprintln!("page: {} bytes, {} frames, {:.1} s, {} attempts, written in {:?}", st.bytes, st.frames, st.duration_s, st.attempts_shown, st.elapsed);
    let data = page_data(&std::fs::read_to_string(&page).unwrap());
    let url = |q: &str| format!("file://{}?{q}", page.display());

    // Two times: the start of moveToPlace (gripper over the start table) and
    // its end (over the goal table).
    let j = plan.steps.iter().position(|s| s.operator == "moveToPlace").unwrap();
    let times = [data["steps"][j]["t"].as_f64().unwrap(), data["steps"][j + 1]["t"].as_f64().unwrap()];
    let ee = p.scene.robot.ee_link();
    let mut shots = Vec::new();
    let mut dom_at_t = String::new();
    for (k, t) in times.iter().enumerate() {
        let profile = tempfile::tempdir().unwrap();
        let dom = run_chromium(&bin, profile.path(), &url(&format!("t={t}")), "--dump-dom");
        assert!(dom.contains(&format!("t = {t:.2} / ")), "the page did not open at t = {t}");
        dom_at_t = dom.clone();
        assert!(dom.contains(r#"id="status" data-state="ok""#), "the page reported a problem at t = {t}: {}", status_of(&dom));
        let profile = tempfile::tempdir().unwrap();
        let shot = dir.path().join(format!("t{k}.png"));
        run_chromium(&bin, profile.path(), &url(&format!("t={t}")), &format!("--screenshot={}", shot.display()));
        if let Ok(keep) = std::env::var("METATAMP_KEEP_SCREENSHOTS") {
            std::fs::copy(&shot, Path::new(&keep).join(format!("view_t{k}.png"))).unwrap();
        }
        let (w, h, px) = rgb(&shot);
        assert_eq!((w, h), WINDOW, "screenshot size");
        let f = (t * data["fps"].as_f64().unwrap()).round() as usize;
        let g = frame_poses(&data, f)[ee];
        shots.push((px, project(&data, Point3::new(g[0], g[1], g[2]))));
    }
    let (a, b) = (&shots[0].0, &shots[1].0);
    // Not a blank canvas: many colours in the 3-D view.
    let mut colours: Vec<[u8; 3]> = (0..CANVAS.1).step_by(4).flat_map(|y| (0..CANVAS.0).step_by(4).map(move |x| a[y * WINDOW.0 + x])).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 50, "the 3-D view has only {} colours: nothing drawn?", colours.len());
    // The arm moved: pixels changed around the gripper's projected place at
    // both times, and the view did not change everywhere (same camera).
    let changed_near = |(cx, cy): (f64, f64)| {
        let mut n = 0;
        for y in (cy as i64 - 60).max(0)..(cy as i64 + 60).min(CANVAS.1 as i64) {
            for x in (cx as i64 - 60).max(0)..(cx as i64 + 60).min(CANVAS.0 as i64) {
                let i = y as usize * WINDOW.0 + x as usize;
                n += differs(a[i], b[i]) as usize;
            }
        }
        n
    };
    for (k, (_, at)) in shots.iter().enumerate() {
        assert!(at.0 > 0.0 && at.0 < CANVAS.0 as f64 && at.1 > 0.0 && at.1 < CANVAS.1 as f64, "gripper {k} projects outside the view: {at:?}");
        let n = changed_near(*at);
        eprintln!("gripper at t = {:.2} s projects to ({:.0}, {:.0}); {n} pixels changed near it", times[k], at.0, at.1);
        assert!(n > 300, "only {n} pixels changed around the gripper at t = {} ({at:?})", times[k]);
    }
    let total = (0..CANVAS.1).flat_map(|y| (0..CANVAS.0).map(move |x| y * WINDOW.0 + x)).filter(|&i| differs(a[i], b[i])).count();
    let share = total as f64 / (CANVAS.0 * CANVAS.1) as f64;
    eprintln!("{:.1}% of the 3-D view changed", 100.0 * share);
    assert!(share > 0.002 && share < 0.35, "{:.1}% of the view changed between the two times", 100.0 * share);

    // The WebGL 1 path works too (browsers without WebGL 2).
    let profile = tempfile::tempdir().unwrap();
    let dom = run_chromium(&bin, profile.path(), &url("t=1&webgl=1"), "--dump-dom");
    assert!(dom.contains(r#"data-state="ok">ok (WebGL 1"#), "WebGL 1 path: {}", status_of(&dom));

    // Opened without `?t=`, the page plays (how far its clock gets depends on
    // how many frames headless chromium draws in virtual time: not checked),
    // and opened with `?t=` it is paused.
    let profile = tempfile::tempdir().unwrap();
    let dom = run_chromium(&bin, profile.path(), &format!("file://{}", page.display()), "--dump-dom");
    assert!(dom.contains(r#"<button id="play" type="button">Pause</button>"#), "the page does not play on opening");
    assert!(!dom_at_t.contains(r#"<button id="play" type="button">Pause</button>"#), "the page plays although opened with ?t=");

    // A failed attempt is drawn with its colliding bodies in red.
    if st.attempts_shown > 0 {
        let profile = tempfile::tempdir().unwrap();
        let shot = dir.path().join("attempt.png");
        run_chromium(&bin, profile.path(), &url("attempt=1"), &format!("--screenshot={}", shot.display()));
        let (_, _, px) = rgb(&shot);
        let reds = |px: &[[u8; 3]]| (0..CANVAS.1).flat_map(|y| (0..CANVAS.0).map(move |x| y * WINDOW.0 + x)).filter(|&i| px[i][0] > 150 && px[i][1] < 60 && px[i][2] < 60).count();
        // Red where the plan view has (almost) none: how many pixels depends
        // on how deep the first failed attempt's bodies overlap.
        let (red, plain) = (reds(&px), reds(&shots[0].0));
        assert!(red > 100 && red > 10 * plain.max(1), "the failed attempt's bodies are not drawn in red ({red} red pixels, {plain} in the plan view)");
    }

    // The body tree names every body, with a visibility toggle each.
    let kinds_shown: Vec<(String, u64, u64)> = data["attemptKinds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| (k["kind"].as_str().unwrap().to_string(), k["shown"].as_u64().unwrap(), k["total"].as_u64().unwrap()))
        .collect();
    eprintln!("failed attempts by kind (kind, shown, total): {kinds_shown:?}");
    let tree = dom.split(r#"<div id="bodies">"#).nth(1).expect("no body tree (#bodies)");
    for b in data["bodies"].as_array().unwrap().iter().chain(data["extras"].as_array().unwrap()).filter(|b| b["kind"] != "marker") {
        let name = b["name"].as_str().unwrap();
        assert!(tree.contains(&format!(r#"data-body="{name}""#)), "the body tree lacks {name}");
    }
    for o in &p.scene.objects {
        assert!(tree.contains(&format!(r#"<span class="name">{}</span>"#, o.name)), "the body tree does not name {}", o.name);
    }
    assert!(tree.matches(r#"type="checkbox""#).count() >= st.bodies, "not every body has a visibility toggle");
    assert!(tree.contains("goal region"), "the goal table is not marked as the goal region");
    assert!(data["extras"].as_array().unwrap().iter().any(|e| e["name"] == "pedestal"), "no pedestal under the robot");
    // Clicking names a body: the goal table's top centre, drawn at t = 0 (the
    // arm is over the start table), picks "table goal" (the page's id-colour picking).
    let goal = p.scene.tables.iter().find(|t| t.name == "goal").expect("a table named goal").pose.translation.vector;
    let (gx, gy) = project(&data, Point3::new(goal.x, goal.y, goal.z));
    let profile = tempfile::tempdir().unwrap();
    let picked = run_chromium(&bin, profile.path(), &url(&format!("t=0&pick={gx:.0},{gy:.0}")), "--dump-dom");
    assert!(picked.contains(r#"<div class="picked">selected: table goal</div>"#), "a click on the goal table at ({gx:.0}, {gy:.0}) did not name it: {}", picked.split(r#"class="picked">"#).nth(1).map_or("no #picked", |s| &s[..s.len().min(80)]));
    // The attempt timeline: "K of N shown", one lane per kind the search recorded.
    let (k, n) = (st.failures_shown, st.failures_total);
    assert!(n >= k && k > 0, "the seed-2 search recorded no failed attempt");
    let count = format!("{k} of {n} failed attempts shown");
    assert!(dom.contains(&format!(r#"<span id="tl-count">{count}"#)), "the timeline does not say {count:?}");
    assert!(dom.contains(&format!(r#"id="attempts-count">{count}"#)), "the attempt list does not say {count:?}");
    for (kind, shown, total) in kinds_shown.iter().filter(|k| k.2 > 0) {
        let title = data["attemptKinds"].as_array().unwrap().iter().find(|x| x["kind"] == kind.as_str()).unwrap()["title"].as_str().unwrap().to_string();
        assert!(dom.contains(&format!(r#"<span class="lane-name" style="color: "#)), "no timeline lane");
        assert!(dom.contains(&format!("{title} ({shown}/{total})")), "the timeline has no lane {title} ({shown}/{total})");
        assert!(dom.contains(&format!("{title}: {shown} of {total} shown")), "the list has no section {title}: {shown} of {total} shown");
    }
    assert_eq!(dom.matches(r#"class="tick"#).count(), k, "one timeline tick per attempt shown");

    // Without WebGL (chromium's --disable-3d-apis): no error, the steps and the failures as text.
    let profile = tempfile::tempdir().unwrap();
    let dom = run_chromium_with(&bin, profile.path(), &url("t=1"), "--dump-dom", &["--disable-3d-apis"]);
    assert!(dom.contains(r#"data-state="nowebgl">no WebGL: text only"#), "no-WebGL fallback: {}", status_of(&dom));
    assert!(dom.contains("No WebGL: the 3-D view is off"), "the fallback does not say why the view is blank");
    let steps = dom.split(r#"<ol id="steps">"#).nth(1).expect("no step list").split("</ol>").next().unwrap();
    assert_eq!(steps.matches("<li").count(), plan.steps.len(), "the fallback lists {} of {} steps", steps.matches("<li").count(), plan.steps.len());
    for s in &plan.steps {
        assert!(steps.contains(&format!("<b>{} {}</b>", s.operator, s.args.join(", "))), "the fallback does not list step {} {:?}", s.operator, s.args);
    }
    assert!(dom.contains(&format!(r#"id="attempts-count">{count}"#)), "the fallback does not list the failures ({count})");
    let first = data["attempts"][0]["text"].as_str().unwrap().replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
    assert!(dom.contains(&first), "the fallback does not list the failed attempt {first:?}");

    // Every kind of failure: the random sampler with a small motion-planner
    // allotment on the 5-object seed-3 problem (IK unreachable, motion planner out of
    // its allotment, effects not achieved, collisions), capped per kind.
    let (fp, fout) = solve_failing(&d, 5, 3);
    let fpage = dir.path().join("failures.html");
    let fst = write_plan_html(&fpage, &d, &fp, fout.plan.as_ref(), Some(&fout.attempts), "failed attempts").unwrap();
    let fdata = page_data(&std::fs::read_to_string(&fpage).unwrap());
    let fkinds: Vec<(String, u64, u64)> = fdata["attemptKinds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| (k["kind"].as_str().unwrap().to_string(), k["shown"].as_u64().unwrap(), k["total"].as_u64().unwrap()))
        .collect();
    eprintln!("failing search: {:?}, {} bytes, failed attempts by kind (kind, shown, total): {fkinds:?}", fout.stop, fst.bytes);
    let profile = tempfile::tempdir().unwrap();
    let furl = |q: &str| format!("file://{}?{q}", fpage.display());
    let fdom = run_chromium(&bin, profile.path(), &furl("attempt=1"), "--dump-dom");
    assert!(fdom.contains(r#"id="status" data-state="ok""#), "the failures page reported a problem: {}", status_of(&fdom));
    let fcount = format!("{} of {} failed attempts shown", fst.failures_shown, fst.failures_total);
    assert!(fdom.contains(&format!(r#"<span id="tl-count">{fcount}"#)), "the timeline does not say {fcount:?}");
    for kind in ["ik", "motion", "effect"] {
        let (_, shown, total) = fkinds.iter().find(|k| k.0 == kind).unwrap();
        assert!(*shown > 0, "the failing search recorded no {kind} failure");
        assert!(*shown <= metatamp::view::MAX_ATTEMPTS as u64 && shown <= total);
    }
    for a in fdata["attempts"].as_array().unwrap() {
        let nd = fdata["dynamic"].as_array().unwrap().len();
        let states = fdata["attemptStates"]["sec"][1].as_u64().unwrap() as usize / (2 * 7 * nd);
        assert!(a["poses"].as_array().is_some_and(|p| p.len() == nd) || a["s"].as_u64().is_some_and(|s| (s as usize) < states), "attempt {} has no poses to draw", a["n"]);
        match a["kind"].as_str().unwrap() {
            "ik" => assert!(a["target"].is_array(), "IK failure {} without its target pose", a["n"]),
            "motion" => assert!(a["gs"].is_u64(), "motion failure {} without its goal configuration", a["n"]),
            "effect" => assert!(a["loss"].as_f64().is_some_and(|l| l > 0.0) && a["target"].is_array(), "effect failure {} without loss and pose", a["n"]),
            _ => {}
        }
    }
    if fst.failures_total > fst.failures_shown {
        assert!(fcount.contains(" of ") && fdom.contains("(at most 60 of each kind)"), "capped attempts without saying so");
    }

    // Screenshots for docs/img (tools/viewer_screenshots.sh).
    if let Ok(keep) = std::env::var("METATAMP_KEEP_SCREENSHOTS") {
        let keep = Path::new(&keep);
        std::fs::copy(&page, keep.join("viewer_5obj.html")).unwrap();
        let mid = data["steps"][plan.steps.len() / 2]["t"].as_f64().unwrap() + 0.4;
        let shot = |q: &str, name: &str, extra: &[&str]| {
            let profile = tempfile::tempdir().unwrap();
            run_chromium_with(&bin, profile.path(), &url(q), &format!("--screenshot={}", keep.join(name).display()), extra);
        };
        shot(&format!("t={mid:.2}"), "viewer_5obj_midway.png", &[]);
        shot("t=1", "viewer_nowebgl.png", &["--disable-3d-apis"]);
        std::fs::copy(&fpage, keep.join("viewer_failures.html")).unwrap();
        for (kind, _, _) in fkinds.iter().filter(|k| k.1 > 0) {
            // An effect failure at the goal table tells more than one at the start table.
            let atts = fdata["attempts"].as_array().unwrap();
            let i = atts
                .iter()
                .position(|a| a["kind"] == kind.as_str() && a["fluent"].as_str().is_none_or(|f| f.starts_with("AtPlace")))
                .or_else(|| atts.iter().position(|a| a["kind"] == kind.as_str()))
                .unwrap();
            let profile = tempfile::tempdir().unwrap();
            run_chromium(&bin, profile.path(), &furl(&format!("attempt={}", i + 1)), &format!("--screenshot={}", keep.join(format!("viewer_failure_{kind}.png")).display()));
        }
    }
}

