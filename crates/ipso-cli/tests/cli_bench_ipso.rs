//! `ipso bench ipso` through the binary: it times the recorded maze replans by phase and writes
//! them as JSON; a states file of the wrong task, of another format or that does not exist is
//! refused with a message naming it; `--realtime` counts late calls in an eval's summary.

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
