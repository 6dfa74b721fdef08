//! `metatamp plugins`: what the loader finds, and why files were refused.

use std::process::ExitCode;

use clap::Args;
use metatamp::plugin::{PluginMeta, discover_in, search_path};
use metatamp::plugin_api::PluginKind;

use super::Global;

#[derive(Debug, Args)]
pub struct PluginsArgs {
    /// Print the listing as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// List planner variants without their parameters.
    #[arg(long)]
    pub brief: bool,
}

pub fn run(global: &Global, args: PluginsArgs) -> anyhow::Result<ExitCode> {
    let dirs = search_path(&global.plugin_dirs);
    let infos = discover_in(&dirs);
    if args.json {
        let list: Vec<serde_json::Value> = infos
            .iter()
            .map(|i| match &i.result {
                Ok(m) => serde_json::json!({
                    "path": i.path.display().to_string(),
                    "kind": m.kind.as_str(),
                    "name": m.name,
                    "crate_version": m.crate_version,
                    "abi_version": m.abi_version,
                    "api_version": m.api_version,
                    "rustc_version": m.rustc_version,
                    "description": m.description,
                    "describe": m.describe.as_deref().and_then(|d| serde_json::from_str::<serde_json::Value>(d).ok()),
                }),
                Err(e) => serde_json::json!({ "path": i.path.display().to_string(), "error": e.to_string() }),
            })
            .collect();
        let dirs: Vec<serde_json::Value> = dirs
            .iter()
            .map(|d| serde_json::json!({ "path": d.path.display().to_string(), "origin": d.origin.as_str() }))
            .collect();
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "search_path": dirs, "plugins": list }))?);
        return Ok(ExitCode::SUCCESS);
    }

    println!("Plugin search path (first match of a name wins):");
    for d in &dirs {
        println!("  {} ({})", d.path.display(), d.origin.as_str());
    }
    let good: Vec<_> = infos.iter().filter_map(|i| i.meta().map(|m| (i, m))).collect();
    println!();
    if good.is_empty() {
        println!("No plugins found. Build the workspace's plugins with `cargo build --workspace`.");
    } else {
        println!("Plugins:");
        let mut seen: Vec<(PluginKind, &str, String)> = Vec::new();
        for (i, m) in &good {
            let path = i.path.display().to_string();
            // The loader takes the first file of a kind and name (a learner
            // and a planner may share a name); later ones are shadowed.
            if let Some((_, _, first)) = seen.iter().find(|(k, n, _)| *k == m.kind && *n == m.name) {
                println!("  ({} {} at {path} is shadowed by {first})", m.kind.as_str(), m.name);
                continue;
            }
            print_plugin(m, &path, !args.brief);
            seen.push((m.kind, &m.name, path));
        }
    }
    let broken: Vec<_> = infos.iter().filter_map(|i| i.result.as_ref().err().map(|e| (i, e))).collect();
    if !broken.is_empty() {
        println!();
        println!("Files that failed checks:");
        for (i, e) in broken {
            println!("  {}", i.path.display());
            println!("      {e}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn print_plugin(m: &PluginMeta, path: &str, with_params: bool) {
    println!(
        "  {} {} {} (ABI {}, API {}, {})",
        m.kind.as_str(),
        m.name,
        m.crate_version,
        m.abi_version,
        m.api_version,
        m.rustc_version
    );
    println!("      {path}");
    println!("      {}", m.description);
    let Some(desc) = m.describe.as_deref() else { return };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(desc) else {
        println!("      (describe() returned invalid JSON: {desc})");
        return;
    };
    let default = v.get("default_variant").and_then(|d| d.as_str()).unwrap_or("");
    for var in v.get("variants").and_then(|x| x.as_array()).into_iter().flatten() {
        let name = var.get("name").and_then(|n| n.as_str()).unwrap_or("?");
        let mark = if name == default { " (default)" } else { "" };
        println!("      variant {}:{name}{mark}", m.name);
        if !with_params {
            continue;
        }
        for p in var.get("params").and_then(|x| x.as_array()).into_iter().flatten() {
            let pn = p.get("name").and_then(|n| n.as_str()).unwrap_or("?");
            let doc = p.get("doc").and_then(|n| n.as_str()).unwrap_or("");
            println!("          {pn}: {doc}");
        }
    }
}
