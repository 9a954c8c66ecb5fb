//! `ipso train`: train a diffusion policy from a TOML config (see `configs/`).

use super::datasets::{DataSpec, PUSHT_FRAME, load_episodes, load_image_episodes};
use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_policy::train::{RunOptions, TrainConfig, Trainer, policy_dir, run_training};
use serde::Deserialize;
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `ipso train`.
#[derive(Args)]
pub struct TrainArgs {
    /// The TOML training config.
    #[arg(long)]
    pub config: PathBuf,
    /// Continue the run in the output directory from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Stop (with a checkpoint) once this many total steps are done; resume later.
    #[arg(long)]
    pub stop_at: Option<usize>,
    /// Override the config's output directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a config key by its dotted name (repeatable), e.g. `--set train.lr=3e-4`;
    /// checked like the file, and recorded in the run's provenance.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// A training config file: where to write, what data, how to train.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainFile {
    /// Output directory (`checkpoint/`, `policy/`, `train_log.jsonl`).
    pub out: PathBuf,
    /// The demonstrations.
    pub data: DataSpec,
    /// Training settings.
    pub train: TrainConfig,
}

/// Read and parse a training config, with `sets` (`KEY=VALUE`, dotted keys) laid over it;
/// returns the config and its text as used (the file's, plus a comment per override).
pub fn read_train_file(path: &std::path::Path, sets: &[String]) -> Result<(TrainFile, String)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config {}", path.display()))?;
    parse_train_file(text, path, sets)
}

/// [`read_train_file`] on the text of a config (`path` only names it in errors).
pub fn parse_train_file(
    mut text: String,
    path: &std::path::Path,
    sets: &[String],
) -> Result<(TrainFile, String)> {
    let mut doc: toml::Value =
        toml::from_str(&text).with_context(|| format!("invalid config {}", path.display()))?;
    for s in sets {
        super::overrides::apply(&mut doc, &super::overrides::parse(s)?)?;
        TrainFile::deserialize(doc.clone()).with_context(|| format!("--set {s}"))?;
        text.push_str(&format!("\n# --set {s}\n"));
    }
    for key in REQUIRED_KEYS {
        let mut at = Some(&doc);
        for part in key.split('.') {
            at = at.and_then(|v| v.get(part));
        }
        if at.is_none() {
            bail!(
                "invalid config {}: `{key}` is required (a training run never takes it from a \
                 default)",
                path.display()
            );
        }
    }
    let file = TrainFile::deserialize(doc)
        .with_context(|| format!("invalid config {}", path.display()))?;
    Ok((file, text))
}

/// Keys a training config must give itself (or through `--set`): what defines the run.
const REQUIRED_KEYS: [&str; 7] = [
    "out",
    "data.kind",
    "train.horizon",
    "train.obs_steps",
    "train.steps",
    "train.batch_size",
    "train.optim.lr",
];

/// Train a policy.
pub fn run(a: TrainArgs) -> Result<()> {
    let (file, text) = read_train_file(&a.config, &a.set)?;
    let out = a.out.clone().unwrap_or(file.out.clone());
    let image = file.data.kind == "pusht_image";
    let (episodes, frames) = match image {
        true => load_image_episodes(&file.data)?,
        false => (load_episodes(&file.data)?, Vec::new()),
    };
    let extra = match episodes.training_only {
        0 => String::new(),
        n => format!(" ({n} of them training-only rollouts)"),
    };
    eprintln!(
        "data: {} episodes{extra}, {} steps, obs {} / action {} per step",
        episodes.num_episodes(),
        episodes.len(),
        episodes.obs_dim,
        episodes.action_dim
    );
    let provenance = serde_json::json!({
        "config_file": a.config.display().to_string(),
        "config": text,
        "overrides": a.set,
        "data": file.data,
        "episodes": episodes.num_episodes(),
        "steps": episodes.len(),
        "command": std::env::args().collect::<Vec<_>>().join(" "),
    });
    let mut trainer = match image {
        true => Trainer::new_image(file.train, &episodes, &frames, PUSHT_FRAME, provenance)?,
        false => Trainer::new(file.train, &episodes, provenance)?,
    };
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    eprintln!(
        "training {} steps on {} windows -> {}",
        trainer.config().steps,
        trainer.num_train_windows(),
        out.display()
    );
    let report = run_training(
        &mut trainer,
        &RunOptions {
            out_dir: out.clone(),
            resume: a.resume,
            progress: std::io::stderr().is_terminal(),
            stop_at: a.stop_at,
        },
    )?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    if report.finished {
        eprintln!("policy written to {}", policy_dir(&out).display());
    } else {
        eprintln!(
            "stopped at step {}; continue with: ipso train --config {} --resume",
            report.step,
            a.config.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_policy_config_parses_and_validates() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
        let files: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                let name = p.file_name().unwrap().to_string_lossy();
                name.contains("_policy") && name.ends_with(".toml")
            })
            .collect();
        for shipped in ["maze_policy_fourier.toml", "pusht_policy.toml"] {
            assert!(
                files.iter().any(|p| p.ends_with(shipped)),
                "{shipped} in {files:?}"
            );
        }
        for path in &files {
            let (file, _) = read_train_file(path, &[]).unwrap_or_else(|e| panic!("{e:#}"));
            file.train
                .validate()
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(file.train.steps > 0, "{}", path.display());
        }
    }

    #[test]
    fn every_fuzz_seed_of_the_train_target_parses_and_validates() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fuzz/corpus/train_toml");
        let mut n = 0;
        for e in std::fs::read_dir(dir).unwrap() {
            let path = e.unwrap().path();
            let (file, _) = read_train_file(&path, &[]).unwrap_or_else(|e| panic!("{e:#}"));
            file.train
                .validate()
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
        assert!(n >= 4, "{n} seeds");
    }

    #[test]
    fn set_overrides_a_config_key_and_a_misspelt_one_is_named() {
        let path = PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/pusht_policy.toml"
        ));
        let (plain, _) = read_train_file(&path, &[]).unwrap();
        let sets = [
            "train.optim.lr=3e-4".to_string(),
            "train.steps=7".to_string(),
        ];
        let (file, text) = read_train_file(&path, &sets).unwrap();
        assert_eq!((file.train.optim.lr, file.train.steps), (3e-4, 7));
        assert_ne!(plain.train.optim.lr, 3e-4);
        assert!(text.ends_with("# --set train.steps=7\n"), "{text}");
        // A required key left out is named, and --set can give it.
        let dir = std::env::temp_dir().join(format!("ipso-required-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let full = std::fs::read_to_string(&path).unwrap();
        for key in ["horizon", "steps", "lr", "batch_size"] {
            let cut: String = full
                .lines()
                .filter(|l| !l.trim_start().starts_with(&format!("{key} =")))
                .map(|l| format!("{l}\n"))
                .collect();
            let file = dir.join(format!("{key}.toml"));
            std::fs::write(&file, &cut).unwrap();
            let msg = format!("{:#}", read_train_file(&file, &[]).unwrap_err());
            assert!(
                msg.contains(&format!(".{key}` is required")),
                "{key}: {msg}"
            );
        }
        let cut = dir.join("lr.toml");
        let (given, _) = read_train_file(&cut, &["train.optim.lr=1e-4".to_string()]).unwrap();
        assert_eq!(given.train.optim.lr, 1e-4);
        let _ = std::fs::remove_dir_all(&dir);
        let err = read_train_file(&path, &["train.lrr=1".to_string()]).unwrap_err();
        let msg = format!("{err:#}");
        assert!(
            msg.contains("--set train.lrr=1") && msg.contains("lrr"),
            "{msg}"
        );
    }
}
