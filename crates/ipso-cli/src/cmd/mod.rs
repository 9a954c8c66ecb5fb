//! Subcommand implementations, one module each.

pub mod bench;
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
pub mod progress;
pub mod pusht_methods;
pub mod replay;
pub mod run_dir;
pub mod serve;
pub mod shard;
pub mod table;
pub mod table_pusht;
pub mod train;

/// Parse a count that must be at least 1 (trials, jobs, episodes): 0 is refused with a usage
/// error instead of running nothing and printing empty averages.
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("not a count ({e})")),
    }
}
