//! What every evaluation and table shares: loading the policy, the output directory
//! (`methods.json` recording what made the results, so a resumed run never mixes settings or
//! policies; the policy fingerprint; resuming results and timings; `summary.json` and
//! `timing.json`) and the markdown/JSON table files.

use anyhow::{Context, Result, bail};
use ipso_eval::maze::{TimingSummary, TrialTiming};
use ipso_eval::results::{Duplicates, TrialLine, resume_jsonl, resume_jsonl_with};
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
/// Load a policy directory for evaluation, on the burn reference path when `reference`,
/// whatever it observes (the caller checks that).
pub fn load_any_eval_policy(dir: &Path, reference: bool) -> Result<Arc<DiffusionPolicy>> {
    let mut policy = load_policy(dir)?;
    if reference {
        policy = Arc::new((*policy).clone().with_reference_path(true));
    }
    Ok(policy)
}

/// unless its observation and action widths are the task's (`task` names it in the message).
pub fn load_eval_policy(
    dir: &Path,
    reference: bool,
    obs_dim: usize,
    task: &str,
) -> Result<Arc<DiffusionPolicy>> {
    let policy = load_any_eval_policy(dir, reference)?;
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
    let mut timings: Vec<TrialTiming> = resume_jsonl_with(
        &out.join("timing.jsonl"),
        |t| on_disk.contains(&t),
        Duplicates::KeepFirst,
    )?;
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

/// Fingerprint of a policy directory: of its `policy.json` (action steps, sampler, normalisers…)
/// and then its weights, `model.safetensors` or, for sharded weights, the index and its shards
/// in name order ([`ipso_policy::weights::weight_files`]).
pub fn policy_fingerprint(dir: &Path) -> Result<String> {
    let mut files = vec![dir.join("policy.json")];
    files.extend(
        ipso_policy::weights::weight_files(dir)
            .with_context(|| format!("cannot read the policy weights of {}", dir.display()))?,
    );
    files_fingerprint(&files)
}

/// A name for `spec` (a layout or model name, or a path to one) that fits in a directory name:
/// the spec itself, or for a path its last component without extension.
pub fn spec_label(spec: &str) -> String {
    let path = Path::new(spec);
    if path.components().count() <= 1 {
        return spec.to_string();
    }
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| spec.replace(['/', '\\'], "_"))
}

/// Make sure the folder `dir` given with `flag` (`--render`) exists or can be made, before the
/// first trial runs; the message names the flag and the folder.
pub fn check_writable_dir(flag: &str, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{flag}: cannot create the folder {}", dir.display()))
}

/// Make sure the file `file` given with `flag` (`--episodes`, `--out`) can be written, before
/// any work is done: not a folder, its folder made, the file opened for appending (so nothing
/// in it is lost). The message names the flag and the path.
pub fn check_writable_file(flag: &str, file: &Path) -> Result<()> {
    if file.is_dir() {
        bail!("{flag}: {} is a folder, not a file", file.display());
    }
    if let Some(parent) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
        check_writable_dir(flag, parent)?;
    }
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(file)
        .map(|_| ())
        .with_context(|| format!("{flag}: cannot write {}", file.display()))
}

/// The format of run records (`methods.json` and the files beside it): raised whenever what a
/// run records changes, so a directory written by another version is refused, never resumed
/// into.
pub const RUN_FORMAT: u64 = 3;

/// Record `identity` (method, seed, settings, fingerprints…) with the [`RUN_FORMAT`] in
/// `out/methods.json`; when the directory already holds results of another format or made with
/// another identity, refuse.
pub fn check_same_settings(out: &Path, identity: &serde_json::Value) -> Result<()> {
    let path = out.join("methods.json");
    let mut identity = identity.clone();
    if let Some(map) = identity.as_object_mut() {
        map.insert("format".to_string(), RUN_FORMAT.into());
    }
    let has_results = std::fs::metadata(out.join("results.jsonl")).is_ok_and(|m| m.len() > 0);
    if has_results && !path.exists() {
        bail!(
            "{} holds results but no methods.json (written by an older version, or by hand); use another --out or delete it",
            out.display()
        );
    }
    // Without results there is nothing to mix up: the new identity replaces the old one.
    if let (true, Ok(text)) = (has_results, std::fs::read_to_string(&path)) {
        let before: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not valid JSON", path.display()))?;
        let format = before.get("format").and_then(|f| f.as_u64());
        if format != Some(RUN_FORMAT) {
            bail!(
                "{} holds results written by another version of ipso (run format {}, this one writes {RUN_FORMAT}); use another --out or delete it",
                out.display(),
                format.map_or("1 or older".to_string(), |f| f.to_string())
            );
        }
        if before != identity {
            bail!(
                "{} holds results made with other settings (differing in {} of {}); use another --out or delete it",
                out.display(),
                differing_keys(&before, &identity).join(", "),
                path.display()
            );
        }
    }
    ipso_envs::atomic::write(&path, serde_json::to_string_pretty(&identity)?)?;
    Ok(())
}

/// The top-level keys whose values differ between two identities (present in one only
/// included), sorted.
fn differing_keys(a: &serde_json::Value, b: &serde_json::Value) -> Vec<String> {
    let (empty_a, empty_b) = (serde_json::Map::new(), serde_json::Map::new());
    let (ma, mb) = (
        a.as_object().unwrap_or(&empty_a),
        b.as_object().unwrap_or(&empty_b),
    );
    let mut keys: Vec<String> = ma
        .keys()
        .chain(mb.keys())
        .filter(|k| ma.get(*k) != mb.get(*k))
        .cloned()
        .collect();
    keys.sort();
    keys.dedup();
    if keys.is_empty() {
        keys.push("the whole record".to_string());
    }
    keys
}

/// Write `text` to `out/name` atomically, naming the file when that fails.
fn write_in(out: &Path, name: &str, text: &str) -> Result<()> {
    ipso_envs::atomic::write(out.join(name), text)?;
    Ok(())
}

/// When `results.jsonl` holds more trials (`on_disk`) than this run's `--trials` counts, say so
/// in the summary (`results_on_disk`, `note`) and on stderr, so that the summary and the file
/// beside it never disagree silently; otherwise the summary is left as it is.
pub fn note_results_on_disk(summary: &mut serde_json::Value, on_disk: usize, trials: usize) {
    if on_disk <= trials {
        return;
    }
    let note = format!(
        "this summary covers trials 0..{trials} (--trials {trials}); results.jsonl keeps all {on_disk} finished trials"
    );
    eprintln!("note: {note}");
    if let Some(map) = summary.as_object_mut() {
        map.insert("results_on_disk".into(), on_disk.into());
        map.insert("note".into(), note.into());
    }
}

/// With a control period (`--realtime`), add to `summary` how many calls of `timings` ran past
/// it, and print the count.
pub fn note_realtime(
    summary: &mut serde_json::Value,
    timings: &[TrialTiming],
    period: Option<f64>,
) {
    let Some(period) = period else { return };
    let rt = ipso_eval::realtime::RealtimeSummary::of(timings, period);
    eprintln!(
        "real time: {} of {} calls ran past the control period of {:.2} s ({} planned; in {} \
         trials); longest call {}",
        rt.late_calls,
        rt.calls,
        rt.period_s,
        rt.late_planned_calls,
        rt.trials_with_late_calls,
        rt.longest_call_s
            .map_or("-".to_string(), |s| format!("{s:.3} s"))
    );
    summary["realtime"] = serde_json::json!(rt);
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

/// Write `table.md` and `table.json` into `out` and print the markdown.
pub fn write_table(out: &Path, md: &str, table: &serde_json::Value) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_in(out, "table.md", md)?;
    write_in(out, "table.json", &serde_json::to_string_pretty(table)?)?;
    println!("{md}");
    eprintln!("written to {}", out.join("table.md").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policy_fingerprints_follow_the_meta_and_every_shard() {
        use ipso_policy::unet::NamedTensor;
        use ipso_policy::weights::write_weights;
        let dir = std::env::temp_dir().join(format!("ipso-fp-{}", std::process::id()));
        let t = |name: &str, v: f32| NamedTensor {
            name: name.into(),
            shape: vec![8],
            data: vec![v; 8],
        };
        // One weight file: the fingerprint is that of policy.json and the weights end to end.
        write_weights(&dir, &[t("a", 1.0), t("b", 2.0)], 1000).unwrap();
        std::fs::write(dir.join("policy.json"), "{\"action_steps\": 8}").unwrap();
        let single = policy_fingerprint(&dir).unwrap();
        let mut joined = std::fs::read(dir.join("policy.json")).unwrap();
        joined.extend(std::fs::read(dir.join("model.safetensors")).unwrap());
        let joined_file = dir.join("joined.bin");
        std::fs::write(&joined_file, joined).unwrap();
        assert_eq!(single, file_fingerprint(&joined_file).unwrap());
        // Another policy.json (fewer executed steps), same weights: another fingerprint.
        std::fs::write(dir.join("policy.json"), "{\"action_steps\": 2}").unwrap();
        assert_ne!(policy_fingerprint(&dir).unwrap(), single);
        std::fs::write(dir.join("policy.json"), "{\"action_steps\": 8}").unwrap();
        // Two shards of 32 bytes: the fingerprint changes with the second one's values.
        write_weights(&dir, &[t("a", 1.0), t("b", 2.0)], 40).unwrap();
        let sharded = policy_fingerprint(&dir).unwrap();
        write_weights(&dir, &[t("a", 1.0), t("b", 3.0)], 40).unwrap();
        let changed = policy_fingerprint(&dir).unwrap();
        assert!(sharded != single && sharded != changed);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn spec_labels_of_paths_are_one_directory_name() {
        assert_eq!(spec_label("large"), "large");
        assert_eq!(spec_label("/tmp/rv/lay.txt"), "lay");
        assert_eq!(spec_label("models/pusht_dynamics/own_data"), "own_data");
        assert_eq!(spec_label("models/pusht_dynamics/own_data/"), "own_data");
    }

    #[test]
    fn a_directory_without_results_takes_new_settings_and_one_with_results_names_the_change() {
        let out = std::env::temp_dir().join(format!("ipso-same-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&out).unwrap();
        let first = serde_json::json!({"method": "ipso", "seed": 0});
        let second = serde_json::json!({"method": "phr", "seed": 0});
        check_same_settings(&out, &first).unwrap();
        // An empty results file (a run stopped before its first trial) holds nothing to mix.
        std::fs::write(out.join("results.jsonl"), "").unwrap();
        check_same_settings(&out, &second).unwrap();
        std::fs::write(out.join("results.jsonl"), "{}\n").unwrap();
        check_same_settings(&out, &second).unwrap();
        let e = check_same_settings(&out, &first).unwrap_err().to_string();
        assert!(e.contains("differing in method of"), "{e}");
        // A record of an older version (no format, or another one) is refused as such.
        for old in ["{\"method\": \"phr\", \"seed\": 0}", "{\"format\": 1}"] {
            std::fs::write(out.join("methods.json"), old).unwrap();
            let e = check_same_settings(&out, &second).unwrap_err().to_string();
            assert!(e.contains("another version of ipso (run format"), "{e}");
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
}
