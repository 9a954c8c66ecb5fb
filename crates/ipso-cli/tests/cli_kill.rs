//! Kill -9 in the middle of a run, then run the same command again: the evaluation, the table
//! and the training end exactly where an uninterrupted run ends, byte for byte, and the
//! training log has each step once.

mod common;

use common::{assert_same_files, maze_store, root, scratch};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Start `ipso ARGS`, wait until `ready` says the run is partway, and SIGKILL it; fails when
/// the run ends (or 120 s pass) before that.
fn kill_when(args: &[&str], ready: impl Fn() -> bool) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ipso"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the binary starts");
    let start = Instant::now();
    while !ready() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before it could be killed partway");
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "never got partway"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL: no cleanup runs
    child.wait().unwrap();
}

/// Lines of a text file (0 when it does not exist yet).
fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

/// The arguments as `&str`s.
fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// Run `ipso ARGS` to the end.
fn run(args: &[&str]) {
    let (code, _, err) = common::ipso_in(None, args);
    assert_eq!(code, 0, "{args:?}: {err}");
}

#[test]
fn a_killed_eval_resumes_to_the_bytes_of_a_lone_run() {
    let dir = scratch("kill-eval");
    let policy = root().join("models/maze");
    let (lone, cut) = (dir.join("lone"), dir.join("cut"));
    let args = |out: &Path| -> Vec<String> {
        [
            "eval",
            "maze",
            "--method",
            "ipso",
            "--obstacles",
            "policy-path",
            "--trials",
            "6",
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--policy",
            policy.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    run(&strs(&args(&lone)));
    let results = cut.join("results.jsonl");
    kill_when(&strs(&args(&cut)), || lines(&results) >= 2);
    let partial = lines(&results);
    assert!(partial < 6, "killed after {partial} of 6 trials");
    run(&strs(&args(&cut)));
    assert_same_files(&lone, &cut, ["results.jsonl", "paths.jsonl"]);
}

#[test]
fn a_killed_table_resumes_to_the_bytes_of_a_lone_run() {
    let dir = scratch("kill-table");
    let policy = root().join("models/maze");
    let (lone, cut) = (dir.join("lone"), dir.join("cut"));
    let args = |out: &Path| -> Vec<String> {
        [
            "table",
            "maze",
            "--trials",
            "3",
            "--seed",
            "4",
            "--obstacles",
            "horizon",
            "--out",
            out.to_str().unwrap(),
            "--policy",
            policy.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    run(&strs(&args(&lone)));
    // Killed inside IPSO's column, after its first trial.
    let ipso = cut.join("s4/ipso-horizon/results.jsonl");
    kill_when(&strs(&args(&cut)), || lines(&ipso) >= 1);
    run(&strs(&args(&cut)));
    let columns = std::fs::read_dir(lone.join("s4")).unwrap().map(|e| {
        Path::new("s4")
            .join(e.unwrap().file_name())
            .join("results.jsonl")
    });
    assert_same_files(
        &lone,
        &cut,
        columns.chain([Path::new("table.json").to_path_buf()]),
    );
}

#[test]
fn a_killed_training_resumes_to_the_bytes_of_a_lone_run() {
    let dir = scratch("kill-train");
    let data = format!("data.path={}", maze_store(&dir).display());
    let config = root().join("configs/maze_policy_fourier.toml");
    let args = |out: &Path| -> Vec<String> {
        let mut a: Vec<String> = ["train", "--config", config.to_str().unwrap()]
            .map(String::from)
            .to_vec();
        a.extend(["--out".into(), out.to_str().unwrap().into()]);
        for set in [
            data.as_str(),
            "train.steps=60",
            "train.batch_size=8",
            "train.network.down_dims=[8,16]",
            "train.network.n_groups=4",
            "train.network.step_embed_dim=8",
            "train.val_every=0",
            "train.checkpoint_every=5",
            "train.val_windows=8",
        ] {
            a.extend(["--set".into(), set.into()]);
        }
        a
    };
    let (lone, cut) = (dir.join("lone"), dir.join("cut"));
    run(&strs(&args(&lone)));
    let log = cut.join("train_log.jsonl");
    kill_when(&strs(&args(&cut)), || lines(&log) >= 12);
    let mut resume = args(&cut);
    resume.push("--resume".into());
    run(&strs(&resume));
    assert_same_files(&lone, &cut, ["policy/model.safetensors"]);
    // policy.json differs only in its provenance (the command line names the --out).
    let meta = |d: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("policy/policy.json")).unwrap())
                .unwrap();
        v.as_object_mut().unwrap().remove("provenance");
        v
    };
    assert_eq!(meta(&lone), meta(&cut));
    assert_eq!(meta(&cut)["train_step"], 60);
    let steps: Vec<u64> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(steps, (1..=60).collect::<Vec<u64>>(), "each step once");
}
