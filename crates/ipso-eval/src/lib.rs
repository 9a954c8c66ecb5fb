//! Evaluation: trial protocols per task, the episode runner, JSONL results that resume, and
//! pictures of trials.

pub mod maze;
pub mod pusht;
pub mod results;
pub mod seeds;
