//! The PyTorch side of `ipso bench ipso`: runs `bench/torch_ipso.py` on the same states file
//! with the same method settings, policy, planning model, repeats and thread count in a child
//! process, and reads back its medians in the layout of ours (`planned_call`, `phases`,
//! `policy_call`).

use super::bench_ipso::BenchIpsoArgs;
use super::bench_torch::run_script;
use super::methods::MethodSettings;
use serde_json::Value;
use std::path::Path;

/// Run the script; `Err` carries a human-readable reason.
pub fn run_torch_ipso(
    python: &Path,
    script: &Path,
    a: &BenchIpsoArgs,
    settings: &MethodSettings,
    states: &Path,
    threads: usize,
) -> Result<Value, String> {
    let policy = a
        .policy
        .clone()
        .unwrap_or_else(|| Path::new("models").join(&a.task));
    let dynamics = match a.dynamics.as_str() {
        "full" | "weak" => Path::new("models/pusht_dynamics").join(&a.dynamics),
        other => Path::new(other).to_path_buf(),
    };
    let mut args = vec![
        "--task".to_string(),
        a.task.clone(),
        "--policy".to_string(),
        policy.display().to_string(),
        "--states".to_string(),
        states.display().to_string(),
        "--settings".to_string(),
        serde_json::to_string(settings).map_err(|e| e.to_string())?,
        "--repeats".to_string(),
        a.repeats.to_string(),
        "--threads".to_string(),
        threads.to_string(),
    ];
    if a.task == "pusht" {
        args.extend(["--dynamics".to_string(), dynamics.display().to_string()]);
    }
    if let Some(n) = a.limit {
        args.extend(["--limit".to_string(), n.to_string()]);
    }
    let text = run_script(python, script, &args)?;
    let v: Value = serde_json::from_str(&text).map_err(|e| format!("torch JSON: {e}"))?;
    if v["planned_call"]["median_ms"].as_f64().is_none() {
        return Err("torch JSON: no planned_call.median_ms".to_string());
    }
    Ok(v)
}
