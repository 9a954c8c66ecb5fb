//! What a table reports besides its counts: every column's wall times (printed, and written to
//! `timing.json` apart from the table, which is identical for the same seeds), and the maze's
//! Figure-1 pictures (policy | planner | IPSO side by side for every trial all three ran).

use anyhow::{Context, Result};
use ipso_envs::maze::{MazeLayout, save_image_png};
use ipso_eval::maze::{Panel, TimingSummary, TrialPath, TrialRecord, TrialTiming, figure1};
use ipso_eval::results::read_jsonl;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Print the wall times of every column (label, its run directories, one per seed) and write
/// them with their total to `out/timing.json`.
pub fn report_timing(out: &Path, columns: &[(String, Vec<PathBuf>)]) -> Result<()> {
    let mut all = serde_json::Map::new();
    let mut total = 0.0;
    let width = columns
        .iter()
        .map(|(l, _)| l.chars().count())
        .max()
        .unwrap_or(0);
    for (label, dirs) in columns {
        let mut lines: Vec<TrialTiming> = Vec::new();
        for dir in dirs {
            lines.extend(read_jsonl::<TrialTiming>(&dir.join("timing.jsonl"))?);
        }
        let t = TimingSummary::of(&lines);
        total += t.total_s;
        eprintln!(
            "{label:>width$}: {:7.1} s of trials, median trial {:.2} s, median planner call {}",
            t.total_s,
            t.median_trial_s.unwrap_or(0.0),
            t.median_planned_call_s.map_or("-".to_string(), |s| format!(
                "{s:.3} s ({} calls)",
                t.planned_calls
            ))
        );
        all.insert(label.clone(), serde_json::to_value(&t)?);
    }
    eprintln!("{:>width$}: {total:7.1} s", "whole table");
    all.insert("total_s".to_string(), json!(total));
    ipso_envs::atomic::write(out.join("timing.json"), serde_json::to_string_pretty(&all)?)?;
    Ok(())
}

/// Draw policy | planner | IPSO for every trial all three finished; returns how many.
pub fn write_figure1(
    layout: &MazeLayout,
    out: &Path,
    placement: &str,
    dir: &Path,
) -> Result<usize> {
    let load = |method: &str| -> Result<(Vec<TrialRecord>, Vec<TrialPath>)> {
        let d = out.join(format!("{method}-{placement}"));
        Ok((
            read_jsonl(&d.join("results.jsonl"))?,
            read_jsonl(&d.join("paths.jsonl"))?,
        ))
    };
    let runs = [load("policy")?, load("planner")?, load("ipso")?];
    let mut written = 0;
    for first in &runs[0].0 {
        let mut panels = Vec::new();
        for (records, paths) in &runs {
            let rec = records.iter().find(|r| r.trial == first.trial);
            let path = paths.iter().find(|p| p.trial == first.trial);
            if let (Some(rec), Some(path)) = (rec, path) {
                panels.push(Panel {
                    path: &path.path,
                    success: rec.success,
                });
            }
        }
        if panels.len() < runs.len() {
            continue;
        }
        let img = figure1(layout, &first.obstacles, first.start, first.goal, &panels)?;
        let file = dir.join(format!("trial_{:03}.png", first.trial));
        save_image_png(&img, &file).with_context(|| format!("cannot write {}", file.display()))?;
        written += 1;
    }
    Ok(written)
}
