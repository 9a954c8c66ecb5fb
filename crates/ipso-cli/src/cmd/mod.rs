//! Subcommand implementations, one module each.

pub mod bench;
pub mod bench_encoder;
pub mod bench_ipso;
pub mod bench_ipso_states;
pub mod bench_ipso_torch;
pub mod bench_policy;
pub mod bench_pusht;
pub mod bench_torch;
pub mod collect;
pub mod datasets;
pub mod demo;
pub mod dynamics;
pub mod eval_maze;
pub mod eval_pusht;
pub mod lerobot;
pub mod methods;
pub mod overrides;
pub mod planning_model;
pub mod pooled;
pub mod progress;
pub mod pusht_methods;
pub mod replay;
pub mod run_dir;
pub mod run_lock;
pub mod serve;
pub mod shard;
pub mod table;
pub mod table_pusht;
pub mod table_pusht_columns;
pub mod table_reports;
pub mod train;

/// The largest count (trials, jobs, episodes, repeats) a flag accepts: checked before anything
/// is allocated, so a mistyped `--trials 1000000000000` is a usage error, not an abort.
pub const MAX_COUNT: usize = 1_000_000;

/// Parse a count in 1..=[`MAX_COUNT`] (trials, jobs, episodes): 0 is refused with a usage
/// error instead of running nothing and printing empty averages.
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) if n > MAX_COUNT => Err(format!("must be at most {MAX_COUNT}")),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("not a count ({e})")),
    }
}

/// The most worker threads `--jobs` accepts.
pub const MAX_JOBS: usize = 1024;

/// Parse `--jobs`: 1..=[`MAX_JOBS`].
pub fn jobs_count(s: &str) -> Result<usize, String> {
    match at_least_one(s)? {
        n if n > MAX_JOBS => Err(format!("must be at most {MAX_JOBS}")),
        n => Ok(n),
    }
}
