//! Converts a metatamp specializer checkpoint (JSON, from `metatamp
//! meta-train` or `adapt`, any backend) into a `safetensors` file for PyTorch,
//! through the tch backend: the networks are loaded into libtorch tensors and
//! written from there. Labels are `operator[index]`.
//!
//! `cargo run --release --example export -- CHECKPOINT.json OUT.safetensors`
//! (in plugins/specializer-tch, LIBTORCH set; or `bash tools/test-tch.sh` first
//! and use target/tch/release/examples/export).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use metatamp_plugin_api::{NetSpec, SpecializerBackend};
use metatamp_specializer_tch::TchBackend;

fn run(ck: &Path, out: &Path) -> Result<usize, String> {
    let text = std::fs::read_to_string(ck).map_err(|e| format!("{}: cannot read: {e}", ck.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: not a checkpoint (bad JSON: {e})", ck.display()))?;
    let nets = v
        .get("networks")
        .and_then(|n| n.as_array())
        .ok_or_else(|| format!("{}: not a specializer checkpoint (no `networks` array)", ck.display()))?;
    let mut backend = TchBackend::new();
    let mut labels = Vec::new();
    for (k, n) in nets.iter().enumerate() {
        let field = |name: &str| n.get(name).ok_or_else(|| format!("{}: network {k} has no `{name}`", ck.display()));
        let uint = |name: &str| -> Result<usize, String> {
            field(name)?.as_u64().map(|x| x as usize).ok_or_else(|| format!("{}: network {k}: `{name}` is not a count", ck.display()))
        };
        let hidden = field("hidden")?
            .as_array()
            .and_then(|a| a.iter().map(|x| x.as_u64().map(|x| x as usize)).collect::<Option<Vec<_>>>())
            .ok_or_else(|| format!("{}: network {k}: `hidden` is not a list of widths", ck.display()))?;
        let params = field("params")?
            .as_array()
            .and_then(|a| a.iter().map(|x| x.as_f64()).collect::<Option<Vec<_>>>())
            .ok_or_else(|| format!("{}: network {k}: `params` is not a list of numbers", ck.display()))?;
        let spec = NetSpec { inputs: uint("inputs")?, outputs: uint("outputs")?, hidden };
        let id = backend.add_network(&spec, 0).map_err(|e| format!("{}: network {k}: {e}", ck.display()))?;
        backend.set_params(id, &params).map_err(|e| format!("{}: network {k}: {e}", ck.display()))?;
        let op = n.get("operator").and_then(|o| o.as_str()).unwrap_or("?");
        labels.push(format!("{op}[{}]", n.get("index").and_then(|i| i.as_u64()).unwrap_or(0)));
    }
    backend.export_safetensors(out, &labels).map_err(|e| e.to_string())?;
    Ok(nets.len())
}

fn main() -> ExitCode {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [ck, out] = args.as_slice() else {
        eprintln!("usage: export CHECKPOINT.json OUT.safetensors");
        return ExitCode::from(2);
    };
    match run(ck, out) {
        Ok(n) => {
            println!("wrote {n} networks to {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("export: {e}");
            ExitCode::FAILURE
        }
    }
}
