//! What the tables share: the seed list (`--seeds 0,1,2`), a column's trial outcomes pooled
//! over seeds with their 95 % Wilson interval (and the split on the trials whose obstacle
//! blocks the policy's path), the paired McNemar comparison of two columns on the same trials,
//! the caption that states IPSO's objective, and the markdown of a table with several rows.

use super::methods::MethodSettings;
use anyhow::Result;
use ipso_eval::results::{TrialLine, read_jsonl};
use ipso_eval::stats::{Count, mcnemar};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::Path;

/// A list of run seeds, as `--seeds` gives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Seeds(pub Vec<u64>);

/// Parse a seed list `0,1,2` (a clap value parser): at least one seed, none twice.
pub fn parse_seeds(s: &str) -> Result<Seeds, String> {
    let mut seeds = Vec::new();
    for part in s.split(',') {
        let part = part.trim();
        if part.is_empty() {
            return Err(format!(
                "`{s}` is not a seed list: use seeds separated by commas, e.g. 0,1,2"
            ));
        }
        let seed: u64 = part
            .parse()
            .map_err(|_| format!("`{part}` in `{s}` is not a seed (a whole number >= 0)"))?;
        if seeds.contains(&seed) {
            return Err(format!("seed {seed} is given twice in `{s}`"));
        }
        seeds.push(seed);
    }
    Ok(Seeds(seeds))
}

/// The seeds of a table: `--seeds` when given, else `--seed`.
pub fn table_seeds(seed: u64, seeds: &Option<Seeds>) -> Vec<u64> {
    seeds.as_ref().map_or_else(|| vec![seed], |s| s.0.clone())
}

/// `s0` or `s0-1-2`: how a table's default output directory names its seeds.
pub fn seeds_label(seeds: &[u64]) -> String {
    let s: Vec<String> = seeds.iter().map(u64::to_string).collect();
    format!("s{}", s.join("-"))
}

/// One column's outcomes over all its seeds: (seed, trial) → (success, blocks the policy).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outcomes(BTreeMap<(u64, usize), (bool, Option<bool>)>);

impl Outcomes {
    /// Add the trials of one seed: (trial, success, blocks the policy's path).
    pub fn add(
        &mut self,
        seed: u64,
        trials: impl IntoIterator<Item = (usize, bool, Option<bool>)>,
    ) {
        for (t, ok, blocks) in trials {
            self.0.insert((seed, t), (ok, blocks));
        }
    }

    /// Add the trials of seed `seed` below `trials` from the `results.jsonl` in `dir`, each
    /// record read as (success, blocks the policy's path) by `outcome`.
    pub fn add_results<R: serde::de::DeserializeOwned + TrialLine>(
        &mut self,
        seed: u64,
        dir: &Path,
        trials: usize,
        outcome: impl Fn(&R) -> (bool, Option<bool>),
    ) -> Result<()> {
        let records: Vec<R> = read_jsonl(&dir.join("results.jsonl"))?;
        self.add(
            seed,
            records.iter().filter(|r| r.trial() < trials).map(|r| {
                let (ok, blocks) = outcome(r);
                (r.trial(), ok, blocks)
            }),
        );
        Ok(())
    }

    /// Successes of all trials with the interval.
    pub fn count(&self) -> Count {
        Count::new(self.0.values().filter(|v| v.0).count(), self.0.len())
    }

    /// Successes on the trials whose obstacle lies on the policy's path, or None when no trial
    /// records it (no obstacle).
    pub fn blocking(&self) -> Option<Count> {
        let on: Vec<bool> = self
            .0
            .values()
            .filter(|v| v.1 == Some(true))
            .map(|v| v.0)
            .collect();
        let recorded = self.0.values().any(|v| v.1.is_some());
        recorded.then(|| Count::new(on.iter().filter(|&&ok| ok).count(), on.len()))
    }

    /// The JSON of a table cell: successes, trials, interval, and the blocking split.
    pub fn cell(&self) -> serde_json::Value {
        let count = |c: Count| {
            json!({
                "successes": c.successes,
                "trials": c.trials,
                "interval95": [c.low * c.trials as f64, c.high * c.trials as f64],
            })
        };
        let mut v = count(self.count());
        if let Some(b) = self.blocking() {
            v["blocking"] = count(b);
        }
        v
    }

    /// The exact McNemar comparison of `self` (A) against `other` (B) on the trials both ran.
    pub fn paired(&self, other: &Outcomes) -> serde_json::Value {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (key, (ok, _)) in &self.0 {
            if let Some((other_ok, _)) = other.0.get(key) {
                a.push(*ok);
                b.push(*other_ok);
            }
        }
        let p = mcnemar(&a, &b);
        json!({
            "trials": p.trials,
            "only_a": p.only_a,
            "only_b": p.only_b,
            "p_value": p.p_value,
        })
    }
}

/// IPSO's objective and search, stated exactly, for a table's caption.
pub fn ipso_caption(s: &MethodSettings, literal: Option<&MethodSettings>) -> String {
    let i = &s.ipso;
    let mut text = format!(
        "IPSO (the paper's method): when the first of {draws} policy draws is predicted to \
         violate (Σ G > {thr}), CEM minimises {wa}·C_π + {we}·G + {wm}·Σ relu({margin} − sdf) \
         (G: predicted obstacle steps; C_π at t̂ = {t}, {ad} draw(s)); population {pop}, \
         {el} elites, {it} iterations, started from {prop} radial proposals and the {draws} \
         draws.",
        draws = i.policy_samples,
        thr = i.threshold,
        wa = i.w_align,
        we = i.w_env,
        wm = i.w_margin,
        margin = s.margin,
        t = i.alignment.noise_level,
        ad = i.alignment.draws,
        pop = i.cem.population,
        el = i.cem.elites,
        it = i.cem.iterations,
        prop = i.proposals,
    );
    if let Some(l) = literal {
        text.push_str(&format!(
            " IPSO, paper-literal: the same search on {}·C_π + {}·G, no margin term.",
            l.ipso.w_align, l.ipso.w_env
        ));
    }
    text
}

/// A markdown table: a header row, then one row per (label, cells); a † marks the columns
/// in `extensions`, explained in a footnote, and `notes` follow as lines.
pub fn markdown_rows(
    title: &str,
    header: &[&str],
    extensions: &[(&str, Vec<&str>)],
    rows: &[(String, Vec<String>)],
    notes: &[String],
) -> String {
    let heads: Vec<String> = header
        .iter()
        .map(|h| match extensions.iter().any(|(n, _)| n == h) {
            true => format!("{h} †"),
            false => h.to_string(),
        })
        .collect();
    let mut md = format!(
        "| {title} | {} |\n|---|{}\n",
        heads.join(" | "),
        "---|".repeat(header.len())
    );
    for (label, cells) in rows {
        md.push_str(&format!("| {label} | {} |\n", cells.join(" | ")));
    }
    if !extensions.is_empty() {
        let uses: Vec<String> = extensions
            .iter()
            .map(|(n, e)| format!("{n}: {}", e.join(", ")))
            .collect();
        md.push_str(&format!(
            "\n† extension, beyond the paper's method (docs/protocol.md) — {}.\n",
            uses.join("; ")
        ));
    }
    for n in notes {
        md.push_str(&format!("\n{n}\n"));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_parse_and_bad_ones_are_named() {
        assert_eq!(parse_seeds("0,1,2"), Ok(Seeds(vec![0, 1, 2])));
        assert_eq!(parse_seeds(" 7 "), Ok(Seeds(vec![7])));
        for (bad, needle) in [
            ("", "not a seed list"),
            ("0,,1", "not a seed list"),
            ("0,1,0", "seed 0 is given twice"),
            ("0,x", "`x` in `0,x` is not a seed"),
            ("-1", "`-1` in `-1` is not a seed"),
        ] {
            let e = parse_seeds(bad).unwrap_err();
            assert!(e.contains(needle), "{bad}: {e}");
        }
        assert_eq!(seeds_label(&[0, 1, 2]), "s0-1-2");
        assert_eq!(table_seeds(4, &None), vec![4]);
    }

    #[test]
    fn outcomes_pool_seeds_split_blocking_trials_and_pair_on_common_trials() {
        let mut a = Outcomes::default();
        a.add(0, [(0, true, Some(true)), (1, true, Some(false))]);
        a.add(1, [(0, false, Some(true)), (1, true, Some(true))]);
        let c = a.count();
        assert_eq!((c.successes, c.trials), (3, 4));
        let b = a.blocking().unwrap();
        assert_eq!((b.successes, b.trials), (2, 3));
        let mut none = Outcomes::default();
        none.add(0, [(0, true, None)]);
        assert_eq!(none.blocking(), None);
        assert!(none.cell().get("blocking").is_none());
        // B fails where A succeeds on three of the shared trials; trial (1, 1) only A ran.
        let mut other = Outcomes::default();
        other.add(0, [(0, false, None), (1, false, None)]);
        other.add(1, [(0, false, None)]);
        let p = a.paired(&other);
        assert_eq!(
            (p["trials"].as_u64(), p["only_a"].as_u64()),
            (Some(3), Some(2))
        );
        assert_eq!(p["only_b"], 0);
        assert!((p["p_value"].as_f64().unwrap() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn markdown_marks_extension_columns_and_explains_them() {
        let md = markdown_rows(
            "maze",
            &["IPSO", "IPSO+"],
            &[("IPSO+", vec!["redirected_samples"])],
            &[("horizon".into(), vec!["1/2".into(), "2/2".into()])],
            &["note".into()],
        );
        assert!(
            md.starts_with("| maze | IPSO | IPSO+ † |\n|---|---|---|\n| horizon | 1/2 | 2/2 |")
        );
        assert!(md.contains(
            "† extension, beyond the paper's method (docs/protocol.md) — IPSO+: redirected_samples."
        ));
        assert!(md.ends_with("\nnote\n"));
    }
}
