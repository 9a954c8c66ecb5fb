//! Scaling out with an existing scheduler: `--shard K/N` runs only the trials whose index is
//! K modulo N (each shard into its own `--out`, in the usual layout), and a table's
//! `--merge DIR…` joins the shards' column directories into one, trial lines in trial order,
//! so the table then reads exactly the results a single run writes.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// One shard of a run: the trials with index ≡ `k` (mod `n`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard's residue.
    pub k: usize,
    /// Number of shards.
    pub n: usize,
}

impl Shard {
    /// Whether trial `index` belongs to this shard.
    pub fn owns(&self, index: usize) -> bool {
        index % self.n == self.k
    }

    /// `K/N`, as typed.
    pub fn label(&self) -> String {
        format!("{}/{}", self.k, self.n)
    }
}

/// Parse `K/N` (a clap value parser): N ≥ 1 shards, 0 ≤ K < N.
pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let bad = || format!("`{s}` is not a shard: use K/N with 0 <= K < N, e.g. 0/4");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || k >= n {
        return Err(bad());
    }
    Ok(Shard { k, n })
}

/// The files of a column directory that hold one line per trial (those a column has).
const TRIAL_FILES: [&str; 3] = ["results.jsonl", "timing.jsonl", "paths.jsonl"];

/// The trial index of a JSONL line.
fn trial_of(line: &str, file: &Path) -> Result<usize> {
    let v: serde_json::Value = serde_json::from_str(line)
        .with_context(|| format!("{} holds a line that is not JSON", file.display()))?;
    v["trial"]
        .as_u64()
        .map(|t| t as usize)
        .with_context(|| format!("{} holds a line without a trial index", file.display()))
}

/// Join the column directory `column` of every shard run in `shards` into `out/column`: the
/// shards' `methods.json` must agree but for their shard, together cover 0..N once, and hold
/// no trial twice; the joined trial files list the lines in trial order and `methods.json` is
/// the shards' record without its shard, as a single run writes it.
pub fn merge_column(shards: &[PathBuf], column: &str, out: &Path) -> Result<()> {
    let mut identity: Option<serde_json::Value> = None;
    let mut seen = Vec::new();
    let mut count = None;
    for dir in shards {
        let path = dir.join(column).join("methods.json");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("--merge: cannot read {}", path.display()))?;
        let mut id: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not valid JSON", path.display()))?;
        let shard = id
            .as_object_mut()
            .and_then(|m| m.remove("shard"))
            .and_then(|s| s.as_str().map(str::to_string))
            .with_context(|| {
                format!(
                    "--merge: {} is not a shard's run (no shard in it)",
                    path.display()
                )
            })?;
        let shard = parse_shard(&shard).map_err(anyhow::Error::msg)?;
        if *count.get_or_insert(shard.n) != shard.n {
            bail!(
                "--merge: {} is shard {} of another split",
                dir.display(),
                shard.label()
            );
        }
        if seen.contains(&shard.k) {
            bail!("--merge: shard {} is given twice", shard.label());
        }
        seen.push(shard.k);
        match &identity {
            None => identity = Some(id),
            Some(first) if *first != id => bail!(
                "--merge: {} was made with other settings than {}",
                path.display(),
                shards[0].join(column).join("methods.json").display()
            ),
            Some(_) => {}
        }
    }
    let n = count.context("--merge needs at least one shard directory")?;
    if seen.len() != n {
        bail!(
            "--merge: {} of {n} shards given (every shard K/{n} is needed once)",
            seen.len()
        );
    }
    let target = out.join(column);
    std::fs::create_dir_all(&target)
        .with_context(|| format!("cannot create {}", target.display()))?;
    for name in TRIAL_FILES {
        let mut lines: Vec<(usize, String)> = Vec::new();
        let mut any = false;
        for dir in shards {
            let file = dir.join(column).join(name);
            let Ok(text) = std::fs::read_to_string(&file) else {
                continue;
            };
            any = true;
            for line in text.lines().filter(|l| !l.trim().is_empty()) {
                lines.push((trial_of(line, &file)?, line.to_string()));
            }
        }
        if !any {
            continue;
        }
        lines.sort_by_key(|(t, _)| *t);
        if let Some(w) = lines.windows(2).find(|w| w[0].0 == w[1].0) {
            bail!(
                "--merge: trial {} appears twice in the shards' {name}",
                w[0].0
            );
        }
        let text: String = lines.iter().map(|(_, l)| format!("{l}\n")).collect();
        let file = target.join(name);
        ipso_envs::atomic::write(&file, text)?;
    }
    let file = target.join("methods.json");
    let id = identity.expect("at least one shard");
    ipso_envs::atomic::write(&file, serde_json::to_string_pretty(&id)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_specs_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_shard("1/3"), Ok(Shard { k: 1, n: 3 }));
        assert!(parse_shard("0/1").unwrap().owns(5));
        let s = parse_shard("2/4").unwrap();
        assert!(s.owns(2) && s.owns(6) && !s.owns(3));
        for bad in ["2/2", "0/0", "1", "a/b", "-1/2", "3/2"] {
            assert!(
                parse_shard(bad).unwrap_err().contains("is not a shard"),
                "{bad}"
            );
        }
    }
}
