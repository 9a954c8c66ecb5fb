//! Evaluation: trial protocols per task, the episode runner, JSONL results that resume,
//! pictures of trials, and the statistics of success counts.

pub mod maze;
pub mod pusht;
pub mod realtime;
pub mod results;
pub mod seeds;
pub mod stats;
