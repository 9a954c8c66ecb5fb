//! `ipso dynamics`: bad inputs give a clear message and exit 1; with the dataset, training is
//! reproducible and the shipped models beat the no-motion baseline, the full one the weak one.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Run the binary with `IPSO_DATA_DIR` set to `data` (or removed), returning (code, stdout,
/// stderr).
fn ipso(args: &[&str], data: Option<&str>) -> (i32, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ipso"));
    c.args(args);
    match data {
        Some(d) => c.env("IPSO_DATA_DIR", d),
        None => c.env_remove("IPSO_DATA_DIR"),
    };
    let out = c.output().expect("the binary runs");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        stderr,
    )
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-dyn-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The repository root (two levels above this crate).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shipped full config with a tiny budget, writing to `out`.
fn tiny_config(dir: &Path, out: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("configs/pusht_dynamics.toml")).unwrap();
    let text: String = text
        .lines()
        .map(|l| match l.split(" = ").next() {
            Some("out") => format!("out = {:?}\n", out.display().to_string()),
            Some("epochs") => "epochs = 1\n".to_string(),
            Some("episodes") => "episodes = 20\n".to_string(),
            _ => format!("{l}\n"),
        })
        .collect();
    assert!(text.contains("epochs = 1\n") && text.contains("episodes = 20\n"));
    let p = dir.join("tiny.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_configs_and_missing_inputs() {
    let dir = scratch("bad");
    let (code, _, err) = ipso(
        &["dynamics", "train", "--config", "/nonexistent/dyn.toml"],
        None,
    );
    assert_eq!(code, 1);
    assert!(err.contains("cannot read config"), "{err}");

    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "out = 3\n[train]\n").unwrap();
    let (code, _, err) = ipso(
        &["dynamics", "train", "--config", bad.to_str().unwrap()],
        None,
    );
    assert_eq!(code, 1);
    assert!(err.contains("invalid config"), "{err}");

    // The tiny config with one setting made invalid: each is refused by name.
    let cfg = tiny_config(&dir, &dir.join("m"));
    let text = std::fs::read_to_string(&cfg).unwrap();
    let zero = dir.join("zero.toml");
    for (from, to, want) in [
        ("epochs = 1", "epochs = 0", "epochs must be positive"),
        (
            "[train]\n",
            "[train]\nrecorded_repeat = 0\n",
            "recorded_repeat must be positive",
        ),
    ] {
        assert!(text.contains(from), "{from:?}");
        std::fs::write(&zero, text.replace(from, to)).unwrap();
        let (code, _, err) = ipso(
            &["dynamics", "train", "--config", zero.to_str().unwrap()],
            None,
        );
        assert_eq!(code, 1);
        assert!(err.contains(want), "{err}");
    }

    // No dataset: unset variable, then a folder without the store.
    let (code, _, err) = ipso(
        &["dynamics", "train", "--config", cfg.to_str().unwrap()],
        None,
    );
    assert_eq!(code, 1);
    assert!(err.contains("IPSO_DATA_DIR"), "{err}");
    let (code, _, err) = ipso(
        &["dynamics", "train", "--config", cfg.to_str().unwrap()],
        Some("/nonexistent"),
    );
    assert_eq!(code, 1);
    assert!(err.contains("PushT dataset not found"), "{err}");

    // Missing and corrupt model directories.
    let (code, _, err) = ipso(&["dynamics", "eval", "--model", "/nonexistent/model"], None);
    assert_eq!(code, 1);
    assert!(err.contains("no such model directory"), "{err}");
    let m = dir.join("corrupt");
    std::fs::create_dir_all(&m).unwrap();
    std::fs::write(m.join("config.json"), "{ not json").unwrap();
    let (code, _, err) = ipso(&["dynamics", "eval", "--model", m.to_str().unwrap()], None);
    assert_eq!(code, 1);
    assert!(
        err.contains("config.json") && err.contains("not a model config"),
        "{err}"
    );
}

/// The mean block error columns (1, 8, 16 steps) of the row whose name starts with `name`.
fn means(table: &str, name: &str) -> [f64; 3] {
    let c = cells(table, name);
    [c[0], c[2], c[4]]
}

/// The mean agent error columns (1, 8, 16 steps) of the row whose name starts with `name`.
fn agent_means(table: &str, name: &str) -> [f64; 3] {
    let c = cells(table, name);
    [c[6], c[7], c[8]]
}

/// The numbers of the row whose name starts with `name`.
fn cells(table: &str, name: &str) -> Vec<f64> {
    let row = table
        .lines()
        .find(|l| l.starts_with(&format!("| {name}")))
        .unwrap_or_else(|| panic!("no row {name} in\n{table}"));
    row.split('|')
        .filter_map(|c| c.trim().parse().ok())
        .collect()
}

#[test]
#[ignore = "needs IPSO_DATA_DIR (the PushT dataset)"]
fn training_is_reproducible_and_shipped_models_are_ordered() {
    let data = std::env::var("IPSO_DATA_DIR").expect("IPSO_DATA_DIR");
    let dir = scratch("data");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let cfg = tiny_config(&dir, &a);
    for out in [&a, &b] {
        let (code, _, err) = ipso(
            &[
                "dynamics",
                "train",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            Some(&data),
        );
        assert_eq!(code, 0, "{err}");
        assert!(err.contains("epoch 1/1"), "progress goes to stderr: {err}");
    }
    let w = |d: &Path| std::fs::read(d.join("model.safetensors")).unwrap();
    assert_eq!(w(&a), w(&b), "same seed, same weights");

    let full = root().join("models/pusht_dynamics/full");
    let weak = root().join("models/pusht_dynamics/weak");
    let (code, out, err) = ipso(
        &[
            "dynamics",
            "eval",
            "--model",
            full.to_str().unwrap(),
            "--model",
            weak.to_str().unwrap(),
        ],
        Some(&data),
    );
    assert_eq!(code, 0, "{err}");
    let f = means(&out, &full.display().to_string());
    let wk = means(&out, &weak.display().to_string());
    let oracle = means(&out, "oracle");
    let still = means(&out, "no motion");
    for k in 0..3 {
        assert!(f[k] < wk[k], "full {f:?} vs weak {wk:?}");
        assert!(f[k] < still[k], "full {f:?} vs no motion {still:?}");
        assert!(oracle[k] < f[k], "oracle {oracle:?} vs full {f:?}");
    }
    assert!(
        wk[1] < still[1],
        "weak {wk:?} vs no motion {still:?} at 8 steps"
    );
    // The agent: the simulator's is exact, standing still is far off, the models in between.
    let (fa, sa) = (
        agent_means(&out, &full.display().to_string()),
        agent_means(&out, "no motion"),
    );
    let oa = agent_means(&out, "oracle");
    for k in 0..3 {
        assert!(
            oa[k] < 0.05 && fa[k] < sa[k],
            "oracle {oa:?}, full {fa:?}, still {sa:?}"
        );
    }
    assert!(sa[1] > 10.0, "the demonstrations' agent moves: {sa:?}");
}
