//! Shared by the viewer tests: a solved 5-object plan, and reading the data
//! a page embeds.
#![allow(dead_code)]

use std::path::PathBuf;
use std::time::Duration;

use metatamp_rrt_connect::RrtConnect;
use metatamp_tamp::search::SearchOutcome;
use metatamp_tamp::{Domain, Handcrafted, Problem, SearchConfig, Searcher, generate};
use serde_json::Value;

pub fn domain() -> Domain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../domains/tabletop.rhai");
    Domain::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The hand-crafted search on eval_mix_all with `n` objects, `seed` (the
/// CLI's `plan --objects 5 --seed 2` problem for n = 5, seed = 2).
pub fn solve(d: &Domain, n: usize, seed: u64) -> (Problem, SearchOutcome) {
    let p = generate(d, "eval_mix_all", n, seed).unwrap_or_else(|e| panic!("{e}"));
    let mut planner = RrtConnect::new(seed);
    let mut strategy = Handcrafted;
    let config = SearchConfig { timeout: Duration::from_secs(30), seed, record_attempt_states: true, ..SearchConfig::default() };
    let mut s = Searcher { domain: d, problem: &p, planner: &mut planner, strategy: &mut strategy, config: &config, stop: None };
    let out = s.run().unwrap_or_else(|e| panic!("{e}"));
    (p, out)
}

/// The JSON in the page's `<script type="application/json" id="data">`.
pub fn page_data(html: &str) -> Value {
    let start = html.find(r#"<script type="application/json" id="data">"#).expect("no data script");
    let rest = &html[start..];
    let body = &rest[rest.find('>').unwrap() + 1..rest.find("</script>").unwrap()];
    serde_json::from_str(body).expect("the data is valid JSON")
}

pub fn b64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("bad base64 byte {c}"),
    };
    let b = s.as_bytes();
    assert_eq!(b.len() % 4, 0, "base64 length");
    let mut out = Vec::with_capacity(b.len() / 4 * 3);
    for c in b.chunks(4) {
        let pad = c.iter().filter(|&&x| x == b'=').count();
        let n = c.iter().take(4 - pad).enumerate().fold(0u32, |n, (i, &x)| n | (val(x) as u32) << (18 - 6 * i));
        out.extend_from_slice(&[(n >> 16) as u8, (n >> 8) as u8, n as u8][..3 - pad]);
    }
    out
}

/// The page's binary data, inflated.
pub fn blob(data: &Value) -> Vec<u8> {
    let raw = miniz_oxide::inflate::decompress_to_vec_zlib(&b64_decode(data["blob"].as_str().unwrap())).expect("the blob is a zlib stream");
    assert_eq!(raw.len() as u64, data["blobBytes"].as_u64().unwrap());
    raw
}

/// A section `[offset, length]` of the inflated data.
pub fn section<'a>(blob: &'a [u8], sec: &Value) -> &'a [u8] {
    let (at, len) = (sec[0].as_u64().unwrap() as usize, sec[1].as_u64().unwrap() as usize);
    assert_eq!(at % 4, 0, "sections are 4-byte aligned");
    &blob[at..at + len]
}

/// The dequantised poses `[x, y, z, qx, qy, qz, qw]` of the dynamic bodies in frame `f`.
pub fn frame_poses(data: &Value, f: usize) -> Vec<[f64; 7]> {
    let all = blob(data);
    let planes = section(&all, &data["framePoses"]);
    let nd = data["dynamic"].as_array().unwrap().len();
    let n = planes.len() / 2;
    assert_eq!(n, data["frames"].as_u64().unwrap() as usize * nd * 7);
    // Undo the frame-to-frame differences (wrapping i16) up to frame f.
    let stride = nd * 7;
    let mut values = vec![0i16; stride];
    for g in 0..=f {
        for (k, v) in values.iter_mut().enumerate() {
            let i = g * stride + k;
            *v = v.wrapping_add(u16::from_le_bytes([planes[i], planes[n + i]]) as i16);
        }
    }
    let scale = data["posScale"].as_f64().unwrap();
    (0..nd)
        .map(|d| {
            let mut p = [0.0; 7];
            for (k, v) in p.iter_mut().enumerate() {
                let q = values[d * 7 + k] as f64;
                *v = if k < 3 { q * scale } else { q / 32767.0 };
            }
            p
        })
        .collect()
}
