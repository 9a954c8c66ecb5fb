//! Driving a training run: resume, progress bar, JSONL log, validation, periodic checkpoints,
//! optional policy snapshots, and the final policy directory.

use super::trainer::Trainer;
use crate::error::{PolicyError, Result, io_err};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where and how a run writes.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory: `checkpoint/`, `policy/`, `train_log.jsonl`.
    pub out_dir: PathBuf,
    /// Continue from `out_dir/checkpoint` when it exists (otherwise its presence is an error).
    pub resume: bool,
    /// Draw a progress bar on the terminal.
    pub progress: bool,
    /// Stop after this many total steps without finishing the run (a checkpoint is written).
    pub stop_at: Option<usize>,
}

/// Outcome of a run.
#[derive(Debug, Clone, Serialize)]
pub struct TrainReport {
    /// Steps completed in total.
    pub step: usize,
    /// Steps this invocation ran.
    pub steps_run: usize,
    /// Mean training loss over the last up to 100 steps.
    pub recent_loss: f32,
    /// Last validation loss (EMA weights), if any.
    pub val_loss: Option<f32>,
    /// Wall time of this invocation, seconds.
    pub wall_s: f64,
    /// Steps per second of this invocation.
    pub steps_per_s: f64,
    /// Whether the configured number of steps is complete.
    pub finished: bool,
}

#[derive(Serialize)]
struct LogLine {
    step: usize,
    loss: f32,
    lr: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    val_loss: Option<f32>,
    elapsed_s: f64,
}

/// Where the previous checkpoint waits while a new one replaces it.
pub fn aside_dir(ckpt: &Path) -> PathBuf {
    ckpt.with_extension("old")
}

/// Keep the lines of `train_log.jsonl` up to step `upto` (those a resume will not redo, a
/// line cut off by a kill dropped), rewriting the file atomically when anything is dropped,
/// so that every step is logged once.
fn trim_log(path: &Path, upto: usize) -> Result<()> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io_err(path)(e)),
    };
    let mut kept = String::new();
    for line in text.split_inclusive('\n') {
        let step = serde_json::from_str::<serde_json::Value>(line)
            .ok()
            .and_then(|v| v.get("step").and_then(|s| s.as_u64()));
        if line.ends_with('\n') && step.is_some_and(|s| s as usize <= upto) {
            kept.push_str(line);
        }
    }
    if kept.len() != text.len() {
        crate::error::write_file(path, kept)?;
    }
    Ok(())
}

/// Checkpoint directory of a run.
pub fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}

/// Final policy directory of a run.
pub fn policy_dir(out: &Path) -> PathBuf {
    out.join("policy")
}

/// Directory of the EMA policy kept at `step` (`snapshot_every`).
pub fn snapshot_dir(out: &Path, step: usize) -> PathBuf {
    out.join("snapshots").join(format!("step_{step:06}"))
}

/// Run (or resume) training until the configured steps or `opts.stop_at`.
pub fn run_training(trainer: &mut Trainer<'_>, opts: &RunOptions) -> Result<TrainReport> {
    let ckpt = checkpoint_dir(&opts.out_dir);
    let aside = aside_dir(&ckpt);
    if !ckpt.exists() && aside.exists() {
        // Killed while replacing the checkpoint: the previous one is whole.
        std::fs::rename(&aside, &ckpt).map_err(io_err(&ckpt))?;
    }
    if ckpt.exists() {
        if !opts.resume {
            return Err(PolicyError::Config(format!(
                "{} already holds a checkpoint: pass --resume to continue it, or choose another output directory",
                opts.out_dir.display()
            )));
        }
        trainer.load_checkpoint(&ckpt)?;
        eprintln!("resumed from {} at step {}", ckpt.display(), trainer.step());
    }
    std::fs::create_dir_all(&opts.out_dir).map_err(io_err(&opts.out_dir))?;
    let log_path = opts.out_dir.join("train_log.jsonl");
    trim_log(&log_path, trainer.step())?;
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(io_err(&log_path))?;
    let cfg = trainer.config().clone();
    let end = opts.stop_at.unwrap_or(cfg.steps).min(cfg.steps);
    let start_step = trainer.step();
    let bar = if opts.progress {
        let b = ProgressBar::new(cfg.steps as u64);
        b.set_style(
            ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} {per_sec} ETA {eta}")
                .expect("valid template"),
        );
        b.set_position(start_step as u64);
        b
    } else {
        ProgressBar::hidden()
    };
    let started = Instant::now();
    let mut recent: Vec<f32> = Vec::new();
    let mut val_loss = None;
    while trainer.step() < end {
        let step = trainer.step();
        let loss = trainer.train_step()?;
        recent.push(loss);
        if recent.len() > 100 {
            recent.remove(0);
        }
        let done = trainer.step();
        let mut line_val = None;
        if cfg.val_every > 0 && done.is_multiple_of(cfg.val_every) {
            line_val = trainer.val_loss();
            val_loss = line_val.or(val_loss);
        }
        let mean = recent.iter().sum::<f32>() / recent.len() as f32;
        bar.set_message(format!(
            "loss {mean:.4}{}",
            val_loss.map(|v| format!(" val {v:.4}")).unwrap_or_default()
        ));
        bar.inc(1);
        let line = LogLine {
            step: done,
            loss,
            lr: cfg.optim.lr_at(step, cfg.steps),
            val_loss: line_val,
            elapsed_s: started.elapsed().as_secs_f64(),
        };
        // One whole line per write on an unbuffered file: a failure is seen at once.
        let text = serde_json::to_string(&line).expect("serialises") + "\n";
        log.write_all(text.as_bytes())
            .and_then(|()| log.flush())
            .map_err(io_err(&log_path))?;
        if line_val.is_some() && !opts.progress {
            eprintln!(
                "step {done}/{}: loss {mean:.4} val {:.4} ({:.2} steps/s)",
                cfg.steps,
                line_val.unwrap_or(f32::NAN),
                (done - start_step) as f64 / started.elapsed().as_secs_f64()
            );
        }
        if cfg.snapshot_every > 0 && done.is_multiple_of(cfg.snapshot_every) && done < cfg.steps {
            trainer
                .ema_policy()?
                .save(&snapshot_dir(&opts.out_dir, done))?;
        }
        if cfg.checkpoint_every > 0 && done.is_multiple_of(cfg.checkpoint_every) && done < end {
            trainer.save_checkpoint(&ckpt)?;
        }
    }
    bar.finish_and_clear();
    trainer.save_checkpoint(&ckpt)?;
    let finished = trainer.step() >= cfg.steps;
    if finished {
        let policy = trainer.ema_policy()?;
        policy.save(&policy_dir(&opts.out_dir))?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let steps_run = trainer.step() - start_step;
    Ok(TrainReport {
        step: trainer.step(),
        steps_run,
        recent_loss: recent.iter().sum::<f32>() / recent.len().max(1) as f32,
        val_loss,
        wall_s,
        steps_per_s: steps_run as f64 / wall_s.max(1e-9),
        finished,
    })
}
