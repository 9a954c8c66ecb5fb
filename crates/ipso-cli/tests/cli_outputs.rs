//! Nothing lost, nothing silently wrong: a failed write is an error naming the file and leaves
//! no partial file; an existing store is not replaced without `--force`; one run at a time
//! writes into a run directory.

mod common;

use common::{ipso_in, root, scratch};
use std::path::{Path, PathBuf};

/// Run `ipso ARGS` from the workspace root (where the shipped models resolve).
fn ipso(args: &[&str]) -> (i32, String, String) {
    ipso_in(Some(&root()), args)
}

/// A tiny tmpfs of `kb` KiB at a fresh folder, unmounted when dropped; None where mounting is
/// not allowed (not root, or in a container without the capability).
struct TinyDisk(PathBuf);

impl TinyDisk {
    fn new(name: &str, kb: usize) -> Option<Self> {
        let d = scratch(name).join("disk");
        std::fs::create_dir_all(&d).unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kb}k"), "tmpfs"])
            .arg(&d)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("cannot mount a tmpfs here: the tiny-disk part of this test is skipped");
        }
        ok.then_some(Self(d))
    }
}

impl Drop for TinyDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// Every entry under `dir`, recursively, relative to it.
fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in rd {
        let p = e.unwrap().path();
        let name = p.strip_prefix(dir).unwrap().to_string_lossy().to_string();
        if p.is_dir() {
            out.extend(files_under(&p).into_iter().map(|f| format!("{name}/{f}")));
        }
        out.push(name);
    }
    out.sort();
    out
}

#[test]
fn a_full_device_is_an_error_not_a_success() {
    let (code, out, err) = ipso(&["demo", "--out", "/dev/full"]);
    assert_ne!(code, 0, "{out}");
    assert!(!out.contains("picture"), "success claimed: {out}");
    assert!(
        err.contains("/dev/full") && err.contains("No space left"),
        "{err}"
    );
    // Told once, not by the error and again by its context.
    assert_eq!(err.matches("cannot write").count(), 1, "{err}");

    let (code, _, err) = ipso(&["replay", "pusht-fixture", "--out", "/dev/full"]);
    assert_ne!(code, 0);
    assert!(err.contains("/dev/full"), "{err}");
}

#[test]
fn a_full_disk_leaves_no_partial_file() {
    let Some(disk) = TinyDisk::new("full-disk", 16) else {
        return;
    };
    // eval --render: the pictures that fit are whole PNGs; the one that does not is absent.
    let out = disk.0.parent().unwrap().join("eval");
    let render = disk.0.join("render");
    let (code, _, err) = ipso(&[
        "eval",
        "maze",
        "--method",
        "policy",
        "--trials",
        "4",
        "--out",
        out.to_str().unwrap(),
        "--render",
        render.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("No space left") && err.contains("trial_"),
        "{err}"
    );
    for f in files_under(&render) {
        assert!(!f.contains(".tmp"), "a temporary file stayed: {f}");
        image::open(render.join(&f)).unwrap_or_else(|e| panic!("{f} is not a whole PNG: {e}"));
    }
    std::fs::remove_dir_all(&render).unwrap();

    // collect: no store, not even a partial one.
    let store = disk.0.join("d.zarr");
    let (code, _, err) = ipso(&[
        "collect",
        "maze",
        "--layout",
        "umaze",
        "--episodes",
        "300",
        "--out",
        store.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("No space left") && err.contains("d.zarr"),
        "{err}"
    );
    assert!(
        files_under(&disk.0).is_empty(),
        "{:?}",
        files_under(&disk.0)
    );

    // demo and replay: an error, nothing left.
    let png = disk.0.join("big/demo.png");
    std::fs::create_dir_all(png.parent().unwrap()).unwrap();
    std::fs::write(disk.0.join("filler"), vec![0u8; 14 * 1024]).ok();
    let (code, out, err) = ipso(&["demo", "--out", png.to_str().unwrap()]);
    assert_ne!(code, 0, "{out}");
    assert!(err.contains("demo.png"), "{err}");
    let report = disk.0.join("big/replay.json");
    let (code, _, err) = ipso(&["replay", "pusht-fixture", "--out", report.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("replay.json"), "{err}");
    assert!(files_under(&disk.0.join("big")).is_empty());
}

#[test]
fn collect_refuses_an_existing_store_without_force() {
    let dir = scratch("collect-force");
    let store = dir.join("d.zarr");
    let args = |force: bool| {
        let mut v = vec![
            "collect",
            "maze",
            "--layout",
            "umaze",
            "--episodes",
            "3",
            "--out",
            store.to_str().unwrap(),
        ];
        if force {
            v.push("--force");
        }
        v.into_iter().map(str::to_string).collect::<Vec<_>>()
    };
    let run = |force| {
        let a = args(force);
        ipso(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    assert_eq!(run(false).0, 0);
    let before = files_under(&store);
    let (code, _, err) = run(false);
    assert_ne!(code, 0);
    assert!(err.contains("--force") && err.contains("d.zarr"), "{err}");
    assert_eq!(files_under(&store), before, "the store is untouched");
    assert_eq!(run(true).0, 0);
    assert_eq!(files_under(&store), before);
    assert_eq!(files_under(&dir), {
        let mut v: Vec<String> = before.iter().map(|f| format!("d.zarr/{f}")).collect();
        v.push("d.zarr".into());
        v.sort();
        v
    });
}

#[test]
fn a_second_run_into_one_out_is_refused_and_the_first_is_exact() {
    let dir = scratch("lock");
    let eval = |out: &Path, trials: usize| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_ipso"));
        cmd.current_dir(root()).args([
            "eval",
            "maze",
            "--method",
            "ipso",
            "--trials",
            &trials.to_string(),
            "--out",
            out.to_str().unwrap(),
        ]);
        cmd
    };
    // The second run must start while the first holds the lock; a first run that ends sooner
    // (a fast machine) proves nothing, so it is tried again with more trials.
    for trials in [4, 16, 64] {
        let shared = dir.join(format!("shared-{trials}"));
        let mut first = eval(&shared, trials)
            .stderr(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Wait until the first holds the lock, then start the second.
        let lock = shared.join(".ipso.lock");
        let t0 = std::time::Instant::now();
        while std::fs::read_to_string(&lock).map_or(true, |s| s.trim().is_empty()) {
            assert!(t0.elapsed().as_secs() < 60, "the first run never locked");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let second = eval(&shared, trials).output().unwrap();
        let first_still_running = first.try_wait().unwrap().is_none();
        let err = String::from_utf8_lossy(&second.stderr);
        if second.status.success() && !first_still_running {
            // The first had finished and let go of the lock: the race was lost, not the test.
            assert!(first.wait().unwrap().success());
            continue;
        }
        assert_ne!(second.status.code(), Some(0), "{err}");
        assert!(
            err.contains(&format!("PID {}", first.id())) && err.contains("--out"),
            "{err}"
        );
        assert!(first.wait().unwrap().success());
        let lone = dir.join(format!("lone-{trials}"));
        assert!(eval(&lone, trials).output().unwrap().status.success());
        common::assert_same_files(
            &shared,
            &lone,
            [
                "results.jsonl",
                "paths.jsonl",
                "summary.json",
                "methods.json",
            ],
        );
        return;
    }
    panic!("every first run ended before the second could start");
}

#[test]
fn a_resume_meeting_two_different_records_of_a_trial_refuses() {
    let dir = scratch("conflict");
    let out = dir.join("run");
    let args = [
        "eval",
        "maze",
        "--method",
        "policy",
        "--trials",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    assert_eq!(ipso(&args).0, 0);
    let results = out.join("results.jsonl");
    let text = std::fs::read_to_string(&results).unwrap();
    let first = text.lines().next().unwrap();
    let changed = first.replacen("\"steps\":", "\"steps\":1", 1);
    assert_ne!(changed, first);
    std::fs::write(&results, format!("{text}{changed}\n")).unwrap();
    let (code, _, err) = ipso(&args);
    assert_ne!(code, 0);
    assert!(err.contains("trial 0 is recorded twice"), "{err}");
    // An identical copy is harmless: kept once.
    std::fs::write(&results, format!("{text}{first}\n")).unwrap();
    assert_eq!(ipso(&args).0, 0);
    assert_eq!(std::fs::read_to_string(&results).unwrap(), text);
}

#[test]
fn train_log_has_each_step_once_after_a_kill_and_resume() {
    let dir = scratch("train-log");
    let out = dir.join("run");
    let config = root().join("configs/maze_policy_fourier.toml");
    let data = format!("data.path={}", common::maze_store(&dir).display());
    let mut args: Vec<String> = ["train", "--config", config.to_str().unwrap()]
        .into_iter()
        .map(String::from)
        .collect();
    args.extend(["--out".into(), out.to_str().unwrap().into()]);
    args.extend(["--set".into(), data]);
    for set in [
        "train.steps=6",
        "train.batch_size=4",
        "train.network.down_dims=[8,16]",
        "train.network.n_groups=4",
        "train.network.step_embed_dim=8",
        "train.val_every=0",
        "train.checkpoint_every=2",
        "train.val_windows=8",
    ] {
        args.extend(["--set".into(), set.into()]);
    }
    let run = |extra: &[&str]| {
        let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
        a.extend(extra);
        ipso(&a)
    };
    assert_eq!(run(&["--stop-at", "4"]).0, 0);
    // A kill after step 5 was logged but before its checkpoint, in the middle of step 6's
    // line, and while the checkpoint was being replaced (the old one moved aside).
    let log = out.join("train_log.jsonl");
    let mut text = std::fs::read_to_string(&log).unwrap();
    text.push_str("{\"step\":5,\"loss\":1.0,\"lr\":0.0,\"elapsed_s\":0.0}\n{\"step\":6,\"lo");
    std::fs::write(&log, text).unwrap();
    std::fs::rename(out.join("checkpoint"), out.join("checkpoint.old")).unwrap();
    let (code, _, err) = run(&["--resume"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("at step 4"), "{err}");
    let steps: Vec<u64> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(steps, [1, 2, 3, 4, 5, 6]);
    assert!(!out.join("checkpoint.old").exists());
}

#[test]
fn counts_and_sizes_out_of_bounds_are_clear_errors() {
    let (code, _, err) = ipso(&["eval", "maze", "--trials", "1000000000000"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--trials") && err.contains("at most 1000000"),
        "{err}"
    );
    let (code, _, err) = ipso(&["eval", "pusht", "--trials", "1", "--jobs", "100000"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--jobs") && err.contains("at most 1024"),
        "{err}"
    );
    let config = root().join("configs/maze_policy_fourier.toml");
    let dir = scratch("bounds");
    let data = format!("data.path={}", common::maze_store(&dir).display());
    let out = dir.join("run");
    for (set, says) in [
        ("train.network.down_dims=[32,0,128]", "channel width of 0"),
        (
            "train.optim.lr=1e30",
            "optim.lr must be in (0, 1], got 1000000000000000000000000000000",
        ),
        (
            "train.batch_size=100000000",
            "batch_size 100000000 must be at most 65536",
        ),
        (
            "train.steps=1000000000000",
            "steps 1000000000000 must be at most",
        ),
    ] {
        let (code, _, err) = ipso(&[
            "train",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            &data,
            "--set",
            set,
        ]);
        assert_eq!(code, 1, "{set}: {err}");
        assert!(err.contains(says), "{set}: {err}");
        assert!(!out.exists(), "{set}: the run directory was made");
    }
}

#[test]
fn a_normaliser_with_min_above_max_is_refused_on_load() {
    let dir = scratch("normaliser");
    let policy = dir.join("policy");
    std::fs::create_dir_all(&policy).unwrap();
    for f in std::fs::read_dir(root().join("models/maze")).unwrap() {
        let p = f.unwrap().path();
        std::fs::copy(&p, policy.join(p.file_name().unwrap())).unwrap();
    }
    let meta = policy.join("policy.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
    v["obs_normalizer"]["min"][2] = serde_json::json!(9.0);
    std::fs::write(&meta, v.to_string()).unwrap();
    let out = dir.join("run");
    let (code, _, err) = ipso(&[
        "eval",
        "maze",
        "--policy",
        policy.to_str().unwrap(),
        "--trials",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("obs_normalizer: dimension 2: min 9 is above max 7"),
        "{err}"
    );
}

#[test]
fn resuming_with_fewer_trials_says_so_in_the_summary() {
    let out = scratch("fewer").join("run");
    let run = |n: &str| {
        ipso(&[
            "eval",
            "maze",
            "--method",
            "policy",
            "--trials",
            n,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    assert_eq!(run("4").0, 0);
    let lone = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(!lone.contains("results_on_disk"), "{lone}");
    let (code, _, err) = run("2");
    assert_eq!(code, 0, "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["trials"], 2);
    assert_eq!(s["results_on_disk"], 4);
    assert!(err.contains("results.jsonl keeps all 4"), "{err}");
    let lines = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 4, "no finished trial is lost");
}
