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
pub mod methods;
pub mod planning_model;
pub mod replay;
pub mod run_dir;
pub mod table;
pub mod table_pusht;
pub mod train;
