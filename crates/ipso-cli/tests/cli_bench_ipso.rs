//! `ipso bench ipso` through the binary: it times the recorded maze replans by phase and writes
//! them as JSON; a states file of the wrong task, of another format or that does not exist is
//! refused with a message naming it; `--realtime` counts late calls in an eval's summary;
//! `ipso bench policy --encoder` times the image encoder and writes it to its JSON, with the
//! torch side skipped without a Python, and refuses bad encoder sizes with a message.

mod common;
use common::{ipso_in, root, scratch};

#[test]
fn the_maze_replans_are_timed_by_phase() {
    let dir = scratch("bench-ipso");
    let out = dir.join("bench.json");
    let (code, stdout, err) = ipso_in(
        Some(&root()),
        &[
            "bench",
            "ipso",
            "--task",
            "maze",
            "--limit",
            "2",
            "--repeats",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("C_pi forwards"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let ours = &v["ours"];
    // The recorded states are calls in which IPSO planned: with the same settings they plan
    // again, so every timed call is a planned one, and its phases fit inside it.
    assert_eq!(ours["planned_call"]["n"], 2, "{ours}");
    assert_eq!(ours["calls_that_did_not_plan"], 0, "{ours}");
    let total = ours["planned_call"]["median_ms"].as_f64().unwrap();
    let align = ours["phases"]["alignment"]["median_ms"].as_f64().unwrap();
    assert!(align > 0.0 && align <= total, "{ours}");
    assert_eq!(ours["policy_call"]["n"], 2, "{ours}");
}

#[test]
fn a_states_file_of_another_task_or_format_is_refused() {
    let dir = scratch("bench-ipso-bad");
    let maze = root().join("bench/states/maze.json");
    let (code, _, err) = ipso_in(
        Some(&root()),
        &[
            "bench",
            "ipso",
            "--task",
            "pusht",
            "--states",
            maze.to_str().unwrap(),
        ],
    );
    assert_ne!(code, 0);
    assert!(err.contains("holds maze states, not pusht"), "{err}");
    let text = std::fs::read_to_string(&maze).unwrap();
    let other = dir.join("other.json");
    std::fs::write(&other, text.replace("\"format\": 1", "\"format\": 9")).unwrap();
    let (code, _, err) = ipso_in(
        Some(&root()),
        &[
            "bench",
            "ipso",
            "--task",
            "maze",
            "--states",
            other.to_str().unwrap(),
        ],
    );
    assert_ne!(code, 0);
    assert!(err.contains("states format 9"), "{err}");
    let missing = dir.join("missing.json");
    let (code, _, err) = ipso_in(
        Some(&root()),
        &[
            "bench",
            "ipso",
            "--task",
            "maze",
            "--states",
            missing.to_str().unwrap(),
        ],
    );
    assert_ne!(code, 0);
    assert!(err.contains("cannot read the states file"), "{err}");
}

#[test]
fn realtime_eval_counts_the_calls_past_the_control_period() {
    let dir = scratch("realtime");
    let out = dir.join("run");
    let (code, _, err) = ipso_in(
        Some(&root()),
        &[
            "eval",
            "maze",
            "--method",
            "policy",
            "--trials",
            "2",
            "--seed",
            "5",
            "--realtime",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("real time:"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let rt = &summary["realtime"];
    // The maze's period: 8 executed steps of 0.04 s.
    assert!(
        (rt["period_s"].as_f64().unwrap() - 0.32).abs() < 1e-9,
        "{rt}"
    );
    // The count agrees with the calls' own times in timing.jsonl.
    let timing = std::fs::read_to_string(out.join("timing.jsonl")).unwrap();
    let (mut calls, mut late, mut listed) = (0, 0, 0);
    for line in timing.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        for r in v["replans"].as_array().unwrap() {
            calls += 1;
            late += usize::from(r["wall_s"].as_f64().unwrap() > 0.32);
        }
        listed += v["late_calls"].as_array().map_or(0, |l| l.len());
    }
    assert_eq!(rt["calls"], calls, "{rt}");
    assert_eq!(rt["late_calls"], late, "{rt}");
    assert_eq!(listed, late);
}

/// A tiny U-Net and a tiny image encoder for `bench policy`, written in `dir`.
fn tiny_bench_configs(dir: &std::path::Path, widths: &str) -> (String, String) {
    let unet = dir.join("unet.toml");
    std::fs::write(
        &unet,
        "action_dim = 2\nhorizon = 16\ncond_dim = 4\ndown_dims = [8, 16]\nkernel_size = 5\n\
         n_groups = 4\nstep_embed_dim = 8\n",
    )
    .unwrap();
    let enc = dir.join("encoder.toml");
    std::fs::write(
        &enc,
        format!(
            "channels = 3\nimage_h = 20\nimage_w = 20\ncrop_h = 16\ncrop_w = 16\n\
             widths = {widths}\nkeypoints = 4\n"
        ),
    )
    .unwrap();
    (
        unet.to_str().unwrap().to_string(),
        enc.to_str().unwrap().to_string(),
    )
}

/// `ipso bench policy` on the tiny configs with `extra` flags, without $IPSO_TORCH_PYTHON.
fn bench_policy(dir: &std::path::Path, widths: &str, extra: &[&str]) -> (i32, String) {
    let (unet, enc) = tiny_bench_configs(dir, widths);
    let out = dir.join("policy.json");
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_ipso"));
    cmd.env_remove("IPSO_TORCH_PYTHON").args([
        "bench",
        "policy",
        "--config",
        &unet,
        "--encoder",
        &enc,
        "--batches",
        "1",
        "--train-batch",
        "2",
        "--repeats",
        "1",
        "--skip-reference",
        "--out",
        out.to_str().unwrap(),
    ]);
    let o = cmd.args(extra).output().expect("the binary runs");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    (o.status.code().unwrap_or(-1), err)
}

#[test]
fn bench_policy_times_the_encoder_without_python() {
    let dir = scratch("bench-encoder");
    let (code, err) = bench_policy(&dir, "[16, 16, 32, 32]", &["--encoder-batches", "1,3"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("torch baseline skipped"), "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).unwrap()).unwrap();
    let e = &v["encoder"];
    assert_eq!(
        e["config"]["widths"],
        serde_json::json!([16, 16, 32, 32]),
        "{e}"
    );
    let rows = e["forward"].as_array().expect("encoder forward rows");
    let batches: Vec<u64> = rows.iter().map(|r| r["batch"].as_u64().unwrap()).collect();
    assert_eq!(batches, [1, 3], "{e}");
    for r in rows {
        assert!(r["ms"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["torch_ms"].is_null(), "{r}");
    }
    assert!(e["torch"].is_null(), "{e}");
    assert!(e["parameters"].as_u64().unwrap() > 0, "{e}");

    // A Python for an encoder LeRobot cannot describe: the torch side says why, the run goes on.
    let (code, err) = bench_policy(
        &dir,
        "[16, 16, 32, 32]",
        &[
            "--encoder-batches",
            "2",
            "--torch-python",
            "/nonexistent/python",
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("torch encoder baseline unavailable") && err.contains("resnet18"),
        "{err}"
    );
}

#[test]
fn bench_policy_refuses_bad_encoder_sizes() {
    let dir = scratch("bench-encoder-bad");
    let (code, err) = bench_policy(&dir, "[16, 24, 32, 32]", &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("encoder.toml") && err.contains("multiple of 16"),
        "{err}"
    );
    let (code, err) = bench_policy(&dir, "[16, 16, 32, 32]", &["--encoder-batches", "5000"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--encoder-batches"), "{err}");
}
