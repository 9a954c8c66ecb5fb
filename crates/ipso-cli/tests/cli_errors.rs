//! The `ipso` binary answers bad input with a clear message and a non-zero exit, never a panic.

mod common;

use common::scratch;

/// The `[train]` keys a training config must give.
const TRAIN: &str =
    "[train]\nhorizon = 16\nobs_steps = 2\nsteps = 10\nbatch_size = 4\n[train.optim]\nlr = 1e-4\n";

/// Run `ipso ARGS`: exit code and stderr.
fn ipso(args: &[&str]) -> (i32, String) {
    let (code, _, err) = common::ipso_in(None, args);
    (code, err)
}

#[test]
fn missing_and_malformed_configs() {
    let (code, err) = ipso(&["train", "--config", "/nonexistent/config.toml"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read config"), "{err}");

    let dir = scratch("cfg");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "out = 3\n[data]\nkind = \"maze\"\n").unwrap();
    let (code, err) = ipso(&["train", "--config", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("invalid config"), "{err}");

    let missing_data = dir.join("nodata.toml");
    std::fs::write(
        &missing_data,
        format!("out = \"x\"\n[data]\nkind = \"maze\"\npath = \"/nonexistent.zarr\"\n{TRAIN}"),
    )
    .unwrap();
    let (code, err) = ipso(&["train", "--config", missing_data.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("nonexistent.zarr"), "{err}");
    // A key that defines the run is never taken from a default.
    let no_lr = dir.join("nolr.toml");
    std::fs::write(
        &no_lr,
        "out = \"x\"\n[data]\nkind = \"maze\"\npath = \"/nonexistent.zarr\"\n[train]\nhorizon = 16\nobs_steps = 2\nsteps = 10\nbatch_size = 4\n",
    )
    .unwrap();
    let (code, err) = ipso(&["train", "--config", no_lr.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("`train.optim.lr` is required"), "{err}");

    // Mirroring is PushT's symmetry; a maze store is refused before it is read.
    let mirrored_maze = dir.join("mirror.toml");
    std::fs::write(
        &mirrored_maze,
        format!("out = \"x\"\n[data]\nkind = \"maze\"\npath = \"/nonexistent.zarr\"\nmirror = true\n{TRAIN}"),
    )
    .unwrap();
    let (code, err) = ipso(&["train", "--config", mirrored_maze.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("data.mirror is for PushT"), "{err}");
}

#[test]
fn missing_or_broken_policy_directory() {
    let (code, err) = ipso(&[
        "eval",
        "maze",
        "--policy",
        "/nonexistent/policy",
        "--trials",
        "1",
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot load the policy"), "{err}");
    // The OS error is told once, not once by the error and again by its source.
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");

    let dir = scratch("policy");
    std::fs::write(dir.join("policy.json"), "{ not json").unwrap();
    let (code, err) = ipso(&["demo", "--policy", dir.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("policy.json"), "{err}");
}

#[test]
fn bad_layout_and_bench_config() {
    let dir = scratch("layout");
    let layout = dir.join("maze.txt");
    std::fs::write(&layout, "####\n#OX#\n####\n").unwrap();
    let out = dir.join("d.zarr");
    let (code, err) = ipso(&[
        "collect",
        "maze",
        "--layout",
        layout.to_str().unwrap(),
        "--episodes",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(err.to_lowercase().contains("x"), "{err}");

    let cfg = dir.join("unet.toml");
    std::fs::write(&cfg, "action_dim = 2\nhorizon = 15\ncond_dim = 4\ndown_dims = [8, 16]\nkernel_size = 5\nn_groups = 4\nstep_embed_dim = 8\n").unwrap();
    let (code, err) = ipso(&["bench", "policy", "--config", cfg.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("horizon"), "{err}");
}

/// The shipped policy, found from the crate directory.
fn shipped_policy() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze").to_string()
}

#[test]
fn bad_method_settings_and_resuming_with_other_settings() {
    let dir = scratch("methods");
    let bad = dir.join("methods.toml");
    std::fs::write(&bad, "[ipso]\nw_algin = 3.0\n").unwrap();
    let policy = shipped_policy();
    let base = ["eval", "maze", "--policy", &policy, "--trials", "1"];
    let (code, err) = ipso(&[&base[..], &["--methods", bad.to_str().unwrap()]].concat());
    assert_eq!(code, 1);
    assert!(
        err.contains("not a valid methods file") && err.contains("w_algin"),
        "{err}"
    );

    let (code, err) = ipso(&[&base[..], &["--t-hat", "1.5"]].concat());
    assert_eq!(code, 1);
    assert!(err.contains("noise_level"), "{err}");

    // IPSO's executed steps must fit the maze policy's horizon (32, 2 observation steps).
    let ipso_base = [
        &base[..],
        &["--method", "ipso", "--obstacles", "policy-path"],
    ]
    .concat();
    let (code, err) = ipso(
        &[
            &ipso_base[..],
            &["--set", "ipso.extensions.action_steps=40"],
        ]
        .concat(),
    );
    assert_eq!(code, 1);
    assert!(
        err.contains("ipso.extensions.action_steps") && err.contains("1..=31"),
        "{err}"
    );
    // The maze's cost reports no goal distance, so a goal weight would do nothing.
    let (code, err) = ipso(&[&ipso_base[..], &["--set", "ipso.extensions.w_goal=0.01"]].concat());
    assert_eq!(code, 1);
    assert!(err.contains("ipso.extensions"), "{err}");
    let (code, err) = ipso(&[&ipso_base[..], &["--set", "ipso.extensions.w_goal=-1"]].concat());
    assert_eq!(code, 1);
    assert!(
        err.contains("ipso.extensions.w_goal") && err.contains(">= 0"),
        "{err}"
    );
    // Removed flags are usage errors.
    let (code, _) = ipso(&[&ipso_base[..], &["--sample-pick", "medoid"]].concat());
    assert_eq!(code, 2);

    let out = dir.join("run");
    let out_s = out.to_str().unwrap();
    let (code, err) = ipso(&[&base[..], &["--method", "phr", "--out", out_s]].concat());
    assert_eq!(code, 0, "{err}");
    let (code, err) = ipso(
        &[
            &base[..],
            &["--method", "phr", "--out", out_s, "--w-align", "5"],
        ]
        .concat(),
    );
    assert_eq!(code, 1);
    assert!(err.contains("other settings"), "{err}");
}

#[test]
fn eval_pusht_rejects_bad_options_and_a_maze_policy() {
    let policy = shipped_policy();
    let base = ["eval", "pusht", "--policy", &policy, "--trials", "1"];
    let (code, err) = ipso(&base);
    assert_eq!(code, 1);
    assert!(err.contains("not a keypoint PushT policy"), "{err}");
    let (code, err) = ipso(&[&base[..], &["--env-seeds", "lucky"]].concat());
    assert_eq!(code, 1);
    assert!(err.contains("--env-seeds"), "{err}");
    let (code, err) = ipso(&[&base[..], &["--obstacles", "many"]].concat());
    assert_eq!(code, 1);
    assert!(err.contains("--obstacles"), "{err}");
    for (r, needle) in [
        ("0", "--obstacle-radius 0: must be in (0, 100] px"),
        ("-3", "--obstacle-radius -3: must be in (0, 100] px"),
        ("500", "--obstacle-radius 500: must be in (0, 100] px"),
        ("nan", "--obstacle-radius NaN: must be in (0, 100] px"),
    ] {
        let (code, err) = ipso(&[&base[..], &["--obstacle-radius", r]].concat());
        assert_eq!(code, 1, "{r}: {err}");
        assert!(err.contains(needle), "{r}: {err}");
    }
}

#[test]
fn tables_refuse_unknown_placements_and_bad_seed_lists() {
    let dir = scratch("table-args");
    let out = dir.join("t");
    let out = out.to_str().unwrap();
    for (args, code, needle) in [
        (
            &["table", "maze", "--obstacles", "anywhere", "--out", out][..],
            1,
            "`anywhere` is not a placement",
        ),
        (
            &[
                "table",
                "maze",
                "--obstacles",
                "horizon,horizon",
                "--out",
                out,
            ],
            1,
            "`horizon` is given twice",
        ),
        (
            &["table", "maze", "--obstacles", "none", "--out", out],
            1,
            "`none` is not a placement",
        ),
        (&["table", "maze", "--seeds", ""], 2, "not a seed list"),
        (
            &["table", "maze", "--seeds", "0,1,0"],
            2,
            "seed 0 is given twice",
        ),
        (&["table", "pusht", "--seeds", "1,,2"], 2, "not a seed list"),
        (
            &["table", "pusht", "--seeds", "3,3"],
            2,
            "seed 3 is given twice",
        ),
        (
            &["table", "maze", "--seed", "1", "--seeds", "0,1"],
            2,
            "cannot be used with",
        ),
    ] {
        let (got, err) = ipso(args);
        assert_eq!(got, code, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    assert!(!dir.join("t").join("s0").exists(), "nothing ran");
}

#[test]
fn counts_of_zero_are_usage_errors() {
    // Zero trials would run nothing and print empty averages; zero jobs would run nothing.
    for args in [
        &["eval", "maze", "--trials", "0"][..],
        &["eval", "pusht", "--trials", "0"],
        &["eval", "pusht", "--trials", "1", "--jobs", "0"],
        &["table", "maze", "--trials", "0"],
        &["table", "pusht", "--jobs", "0"],
        &[
            "collect",
            "maze",
            "--episodes",
            "0",
            "--out",
            "/nonexistent/d.zarr",
        ],
        &[
            "bench",
            "policy",
            "--config",
            "u.toml",
            "--train-batch",
            "0",
        ],
        &["bench", "policy", "--config", "u.toml", "--repeats", "0"],
        &["replay", "pusht", "--limit", "0"],
    ] {
        let (code, err) = ipso(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        let flag = args[args.iter().position(|a| *a == "0").unwrap() - 1];
        assert!(
            err.contains(flag) && err.contains("must be at least 1"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn pusht_settings_the_policy_or_task_cannot_serve() {
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/pusht");
    let out = scratch("pusht-settings");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "pusht",
            "--policy",
            policy,
            "--method",
            "ipso",
            "--model",
            "oracle",
            "--trials",
            "1",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        ipso(&args)
    };
    // A commitment to redirected targets without any redirected samples.
    let (code, err) = run(&["--set", "ipso.extensions.commit_replans=2"]);
    assert_eq!(code, 1);
    assert!(err.contains("ipso.extensions.commit_replans"), "{err}");
    let (code, err) = run(&["--ddim-steps", "0"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("ddim_steps must be in 1..=100, got 0"),
        "{err}"
    );
    let (code, err) = run(&["--sampler", "euler"]);
    assert_eq!(code, 1);
    assert!(err.contains("--sampler `euler`"), "{err}");
    let (code, err) = run(&["--noise-scale", "0"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("noise_scale must be a positive number"),
        "{err}"
    );
    // An ensemble member that is not a model directory is named.
    let (code, err) = run(&["--check-models", "/nonexistent/model"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("cannot load the PushT dynamics model /nonexistent/model"),
        "{err}"
    );
    // A model directory without its files: the OS error is told once.
    let empty = scratch("empty-model");
    let (code, err) = run(&["--check-models", empty.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}

#[test]
fn inputs_that_once_panicked_or_ran_silently_wrong() {
    let pusht = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/pusht");
    // The maze demo with a PushT policy: named as the wrong task, not a shape error.
    let (code, err) = ipso(&["demo", "--policy", pusht]);
    assert_eq!(code, 1);
    assert!(err.contains("is not a maze policy"), "{err}");

    // DDIM steps with the DDPM sampler would be ignored.
    let dir = scratch("odd-options");
    let out = dir.join("e");
    let eval = |extra: &[&str]| {
        let mut args = vec!["eval", "pusht", "--policy", pusht, "--model", "oracle"];
        args.extend_from_slice(&["--trials", "1"]);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        args.extend_from_slice(extra);
        ipso(&args)
    };
    let (code, err) = eval(&["--sampler", "ddpm", "--ddim-steps", "5"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("--ddim-steps") && err.contains("ddpm"),
        "{err}"
    );

    // --episodes naming a folder fails before the first trial, naming the flag.
    let (code, err) = eval(&["--episodes", dir.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(
        err.contains("--episodes") && err.contains("is a folder"),
        "{err}"
    );
    assert!(!err.contains("trial   0"), "a trial ran first: {err}");

    // A fixture case whose action has one number.
    let fixture = dir.join("fixture.json");
    std::fs::write(
        &fixture,
        r#"{"cases": [{"seed": 1, "actions": [[100]], "states": [[1, 2, 3, 4, 5]]}]}"#,
    )
    .unwrap();
    let report = dir.join("r.json");
    let (code, err) = ipso(&[
        "replay",
        "pusht-fixture",
        "--fixture",
        fixture.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("an action needs 2 numbers"), "{err}");
}
