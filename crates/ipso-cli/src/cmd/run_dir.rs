//! What every evaluation and table shares: loading the policy, the output directory
//! (`methods.json` recording what made the results, so a resumed run never mixes settings or
//! policies; the weight fingerprint; resuming results and timings; `summary.json` and
//! `timing.json`) and the markdown/JSON table files.

use anyhow::{Context, Result, bail};
use ipso_eval::maze::{TimingSummary, TrialTiming};
use ipso_eval::results::{TrialLine, resume_jsonl};
use ipso_policy::DiffusionPolicy;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::Path;
use std::sync::Arc;

/// Load a policy directory with a helpful message.
pub fn load_policy(dir: &Path) -> Result<Arc<DiffusionPolicy>> {
    let p = DiffusionPolicy::load(dir)
        .with_context(|| format!("cannot load the policy in {}", dir.display()))?;
    Ok(Arc::new(p))
}

/// Load an evaluation's policy: on the burn reference path when `reference`, and refused
/// unless its observation and action widths are the task's (`task` names it in the message).
pub fn load_eval_policy(
    dir: &Path,
    reference: bool,
    obs_dim: usize,
    task: &str,
) -> Result<Arc<DiffusionPolicy>> {
    let mut policy = load_policy(dir)?;
    if reference {
        policy = Arc::new((*policy).clone().with_reference_path(true));
    }
    if policy.meta.obs_dim != obs_dim || policy.action_dim() != 2 {
        bail!(
            "{} is not a {task} policy (obs_dim {}, action_dim {}; expected {obs_dim} and 2)",
            dir.display(),
            policy.meta.obs_dim,
            policy.action_dim()
        );
    }
    Ok(policy)
}

/// What an evaluation directory already holds.
pub struct Resumed<R> {
    /// Results of the trials below the asked count.
    pub done: Vec<R>,
    /// Their timing lines.
    pub timings: Vec<TrialTiming>,
    /// Every trial with a result on disk (also those at or above the asked count).
    pub on_disk: Vec<usize>,
}

/// Resume an evaluation directory: its results and timing lines for trials below `trials`.
/// Every finished trial stays on disk (a smaller `trials` only reports fewer); timing lines
/// whose trial has no result (cut off mid-trial) are dropped.
pub fn resume_run<R>(out: &Path, trials: usize) -> Result<Resumed<R>>
where
    R: Serialize + DeserializeOwned + TrialLine,
{
    let mut done: Vec<R> = resume_jsonl(&out.join("results.jsonl"), |_| true)?;
    let on_disk: Vec<usize> = done.iter().map(|r| r.trial()).collect();
    let mut timings: Vec<TrialTiming> =
        resume_jsonl(&out.join("timing.jsonl"), |t| on_disk.contains(&t))?;
    done.retain(|r| r.trial() < trials);
    timings.retain(|t| t.trial < trials);
    if !done.is_empty() {
        eprintln!("resuming: {} of {} trials already done", done.len(), trials);
    }
    Ok(Resumed {
        done,
        timings,
        on_disk,
    })
}

/// FNV-1a hash of a file (a policy's or a model's weights), so results of a retrained model
/// are never mixed with older ones.
pub fn file_fingerprint(file: &Path) -> Result<String> {
    files_fingerprint(&[file.to_path_buf()])
}

/// FNV-1a over the bytes of `files` one after the other, as 16 hex digits.
fn files_fingerprint(files: &[std::path::PathBuf]) -> Result<String> {
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    for file in files {
        let bytes =
            std::fs::read(file).with_context(|| format!("cannot read {}", file.display()))?;
        hash = bytes
            .iter()
            .fold(hash, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    }
    Ok(format!("{hash:016x}"))
}

/// Fingerprint of a policy directory's weights: of `model.safetensors` (as
/// [`file_fingerprint`]), or, for sharded weights, of the index and then its shards in name
/// order ([`ipso_policy::weights::weight_files`]).
pub fn policy_weights_fingerprint(dir: &Path) -> Result<String> {
    let files = ipso_policy::weights::weight_files(dir)
        .with_context(|| format!("cannot read the policy weights of {}", dir.display()))?;
    files_fingerprint(&files)
}

/// Record `identity` (method, seed, settings, fingerprints…) in `out/methods.json`; when the
/// directory already holds results made with another identity, refuse.
pub fn check_same_settings(out: &Path, identity: &serde_json::Value) -> Result<()> {
    let path = out.join("methods.json");
    let has_results = std::fs::metadata(out.join("results.jsonl")).is_ok_and(|m| m.len() > 0);
    if has_results && !path.exists() {
        bail!(
            "{} holds results but no methods.json (written by an older version, or by hand); use another --out or delete it",
            out.display()
        );
    }
    if let Ok(text) = std::fs::read_to_string(&path) {
        let before: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not valid JSON", path.display()))?;
        if &before != identity {
            bail!(
                "{} holds results made with other settings ({}); use another --out or delete it",
                out.display(),
                path.display()
            );
        }
    }
    std::fs::write(&path, serde_json::to_string_pretty(identity)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Write `text` to `out/name`, naming the file when that fails.
fn write_in(out: &Path, name: &str, text: &str) -> Result<()> {
    let path = out.join(name);
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Write `summary.json` and `timing.json` (the wall-time summary of `timings`) into `out`;
/// returns the timing summary.
pub fn write_summaries(
    out: &Path,
    summary: &serde_json::Value,
    timings: &[TrialTiming],
) -> Result<TimingSummary> {
    write_in(out, "summary.json", &serde_json::to_string_pretty(summary)?)?;
    let timing = TimingSummary::of(timings);
    write_in(out, "timing.json", &serde_json::to_string_pretty(&timing)?)?;
    Ok(timing)
}

/// A results table as markdown: a header row of columns, then our row and the paper's.
pub fn markdown_table(title: &str, columns: &[&str], cells: &[serde_json::Value]) -> String {
    let row = |f: &dyn Fn(&serde_json::Value) -> String| -> String {
        cells.iter().map(f).collect::<Vec<_>>().join(" | ")
    };
    format!(
        "| {title} | {} |\n|---|{}\n| ours | {} |\n| paper | {} |\n",
        columns.join(" | "),
        "---|".repeat(columns.len()),
        row(&|c| format!("{}/{}", c["successes"], c["trials"])),
        row(&|c| c["paper"].as_str().unwrap_or("-").to_string()),
    )
}

/// Write `table.md` and `table.json` (`{"task", "seed", "rows"}`) into `out` and print the
/// markdown.
pub fn write_table(
    out: &Path,
    task: &str,
    seed: u64,
    md: &str,
    cells: &[serde_json::Value],
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_in(out, "table.md", md)?;
    let json = serde_json::json!({"task": task, "seed": seed, "rows": cells});
    write_in(out, "table.json", &serde_json::to_string_pretty(&json)?)?;
    println!("{md}");
    eprintln!("written to {}", out.join("table.md").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_table_puts_ours_under_the_columns_and_the_paper_below() {
        let cells = [
            serde_json::json!({"successes": 9, "trials": 33, "paper": "25/33"}),
            serde_json::json!({"successes": 0, "trials": 33}),
        ];
        let md = markdown_table("maze (seed 0)", &["IPSO", "Oracle"], &cells);
        assert_eq!(
            md,
            "| maze (seed 0) | IPSO | Oracle |\n|---|---|---|\n| ours | 9/33 | 0/33 |\n| paper | 25/33 | - |\n"
        );
    }

    #[test]
    fn weights_fingerprints_follow_every_shard() {
        use ipso_policy::unet::NamedTensor;
        use ipso_policy::weights::write_weights;
        let dir = std::env::temp_dir().join(format!("ipso-fp-{}", std::process::id()));
        let t = |name: &str, v: f32| NamedTensor {
            name: name.into(),
            shape: vec![8],
            data: vec![v; 8],
        };
        // One file: the fingerprint is that file's.
        write_weights(&dir, &[t("a", 1.0), t("b", 2.0)], 1000).unwrap();
        let single = policy_weights_fingerprint(&dir).unwrap();
        assert_eq!(
            single,
            file_fingerprint(&dir.join("model.safetensors")).unwrap()
        );
        // Two shards of 32 bytes: the fingerprint changes with the second one's values.
        write_weights(&dir, &[t("a", 1.0), t("b", 2.0)], 40).unwrap();
        let sharded = policy_weights_fingerprint(&dir).unwrap();
        write_weights(&dir, &[t("a", 1.0), t("b", 3.0)], 40).unwrap();
        let changed = policy_weights_fingerprint(&dir).unwrap();
        assert!(sharded != single && sharded != changed);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
