//! Tests of the method settings: files, presets, overrides and refusals.

use super::*;
use ipso_steer::extensions::PickKind;

/// A methods file in a fresh temporary folder.
fn file(name: &str, text: &str) -> String {
    let dir = std::env::temp_dir().join(format!("ipso-methods-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

#[test]
fn files_sets_and_flags_resolve_in_order_and_bad_values_are_named() {
    let good = file(
        "good.toml",
        "phr_samples = 4\n[ipso]\nw_align = 20.0\n[ipso.cem]\niterations = 3\n[ipso.extensions]\nredirected_samples = 16\n",
    );
    let args = MethodArgs {
        methods: Some(good.clone()),
        set: vec![
            "ipso.cem.iterations=4".into(),
            "ipso.extensions.commit_replans=3".into(),
            "ipso.w_align = 30".into(),
        ],
        t_hat: Some(0.05),
        w_align: Some(40.0),
        ..Default::default()
    };
    let m = args.resolve(Task::Maze).unwrap();
    assert_eq!(m.phr_samples, 4);
    assert_eq!(m.ipso.cem.iterations, 4, "--set wins over the file");
    assert_eq!(m.ipso.w_align, 40.0, "the flag wins over --set");
    assert_eq!(m.ipso.cem.population, 256, "unset keys keep their defaults");
    assert_eq!(m.ipso.alignment.noise_level, 0.05);
    let ext = &m.ipso.extensions;
    assert_eq!((ext.redirected_samples, ext.commit_replans), (16, 3));
    assert_eq!(
        m.extensions(),
        ["redirected_samples", "commit_replans"],
        "what the table marks"
    );
    // Another task keeps its own defaults under the same file.
    let p = MethodArgs {
        methods: Some(good),
        ..Default::default()
    }
    .resolve(Task::PushT)
    .unwrap();
    assert_eq!((p.margin, p.ipso.w_align), (10.0, 20.0));
    assert_eq!(p.ipso.speeds, [8.0, 15.0]);
    // The swept agent check is PushT's: the maze's G is swept already.
    let swept = MethodArgs {
        methods: Some(file("swept.toml", "swept_agent = true\n")),
        ..Default::default()
    };
    assert!(swept.resolve(Task::PushT).unwrap().swept_agent);
    let err = swept.resolve(Task::Maze).unwrap_err().to_string();
    assert!(err.contains("swept_agent"), "{err}");
    for (text, needle) in [
        ("[ipso]\nw_algin = 1.0\n", "w_algin"),
        ("[ipso]\nwarm_start = true\n", "warm_start"),
        ("[ipso.cem]\nelites = 0\n", "cem.elites"),
        ("[ipso.alignment]\nnoise_level = 2.0\n", "noise_level"),
        (
            "[ipso.extensions]\npolicy_variants = 4\n",
            "ipso.extensions.variant_std",
        ),
        (
            "[ipso.extensions]\nsample_pick = \"medoid\"\n",
            "sample_pick",
        ),
        (
            "[ipso.extensions]\nredirect_distances = [0.0]\n",
            "ipso.extensions.redirect_distances",
        ),
        ("safety = 1.0\n", "safety"),
    ] {
        let err = MethodArgs {
            methods: Some(file("bad.toml", text)),
            ..Default::default()
        }
        .resolve(Task::Maze)
        .unwrap_err();
        assert!(format!("{err:#}").contains(needle), "{text}: {err:#}");
    }
    for (set, needle) in [
        ("ipso.cem.itertions=3", "itertions"),
        (
            "ipso.cem.iterations=three",
            "--set ipso.cem.iterations=three",
        ),
        ("ipso.w_align", "expected KEY=VALUE"),
    ] {
        let err = MethodArgs {
            set: vec![set.into()],
            ..Default::default()
        }
        .resolve(Task::Maze)
        .unwrap_err();
        assert!(format!("{err:#}").contains(needle), "{set}: {err:#}");
    }
    // Flags name themselves and their value.
    let err = MethodArgs {
        t_hat: Some(0.0),
        ..Default::default()
    }
    .resolve(Task::Maze)
    .unwrap_err();
    assert!(
        format!("{err:#}").contains("--t-hat 0: alignment.noise_level"),
        "{err:#}"
    );
    let err = MethodArgs {
        methods: Some("maze_ipso_pluss".into()),
        ..Default::default()
    }
    .resolve(Task::Maze)
    .unwrap_err();
    assert!(
        format!("{err:#}").contains("not a preset (ipso_literal, maze_ipso_plus, "),
        "{err:#}"
    );
}

#[test]
fn every_preset_resolves_for_its_task_and_is_its_shipped_file() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/methods");
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let names: Vec<String> = PRESETS.iter().map(|(n, _)| format!("{n}.toml")).collect();
    assert_eq!(files, names, "configs/methods holds exactly the presets");
    for (name, _) in PRESETS {
        let task = if name.starts_with("maze_") {
            Task::Maze
        } else {
            Task::PushT
        };
        let by_name = MethodArgs {
            methods: Some(name.to_string()),
            ..Default::default()
        }
        .resolve(task)
        .unwrap_or_else(|e| panic!("{name}: {e:#}"));
        let by_file = MethodArgs {
            methods: Some(format!("{dir}/{name}.toml")),
            ..Default::default()
        }
        .resolve(task)
        .unwrap();
        assert_eq!(by_name, by_file);
        // Every preset but the paper-literal objective and the real-time budgets (the
        // reference method with a smaller search) is an extension.
        assert_eq!(
            by_name.extensions().is_empty(),
            name == "ipso_literal" || name.ends_with("_realtime"),
            "{name}: {:?}",
            by_name.extensions()
        );
    }
    // The real-time budget changes the search's size only.
    let rt = MethodArgs {
        methods: Some("maze_realtime".into()),
        ..Default::default()
    }
    .resolve(Task::Maze)
    .unwrap();
    let c = &rt.ipso.cem;
    assert_eq!((c.population, c.elites, c.iterations), (32, 8, 3));
    assert_eq!(rt.ipso.proposals, 16);
    let mut same = rt.clone();
    same.ipso.cem = MethodSettings::maze().ipso.cem;
    same.ipso.proposals = MethodSettings::maze().ipso.proposals;
    assert_eq!(same, MethodSettings::maze());
    let rt = MethodArgs {
        methods: Some("pusht_realtime".into()),
        ..Default::default()
    }
    .resolve(Task::PushT)
    .unwrap();
    let c = &rt.ipso.cem;
    assert_eq!((c.population, c.elites, c.iterations), (64, 32, 3));
    assert_eq!(rt.ipso.policy_samples, 1);
    let mut same = rt.clone();
    same.ipso.cem = MethodSettings::pusht().ipso.cem;
    same.ipso.policy_samples = MethodSettings::pusht().ipso.policy_samples;
    assert_eq!(same, MethodSettings::pusht());
    // The paper-literal objective: C_π + G, no margin term, for both tasks.
    for task in [Task::Maze, Task::PushT] {
        let literal = MethodArgs {
            methods: Some("ipso_literal".into()),
            ..Default::default()
        }
        .resolve(task)
        .unwrap();
        let i = &literal.ipso;
        assert_eq!((i.w_align, i.w_env, i.w_margin), (1.0, 1.0, 0.0));
    }
    // The PushT preset's settings, as the table's columns used them.
    let plus = MethodArgs {
        methods: Some("pusht_ipso_plus".into()),
        ..Default::default()
    }
    .resolve(Task::PushT)
    .unwrap();
    let e = &plus.ipso.extensions;
    assert_eq!((e.policy_variants, e.variant_std), (8, 10.0));
    assert_eq!((e.w_goal, e.sample_pick), (0.005, PickKind::Finish));
    assert!(plus.swept_agent && plus.ipso.policy_samples == 8);
}

#[test]
fn guided_defaults_are_the_swept_best_on_both_tasks() {
    let maze = MethodSettings::maze().guided;
    assert_eq!((maze.step_size, maze.guided_fraction), (0.2, 0.5));
    let pusht = MethodSettings::pusht().guided;
    assert_eq!((pusht.step_size, pusht.guided_fraction), (10.0, 0.5));
    assert_eq!((maze.grad_steps, maze.final_rounds), (5, 2));
}

#[test]
fn every_fuzz_seed_of_the_methods_target_resolves() {
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fuzz/corpus/methods_toml"
    );
    // IPSO_WRITE_FUZZ_SEEDS=1 (re)writes the seeds that list every key, at each task's
    // defaults; the others are the shipped presets.
    if std::env::var_os("IPSO_WRITE_FUZZ_SEEDS").is_some() {
        for (task, name) in [
            (Task::Maze, "all_keys_maze"),
            (Task::PushT, "all_keys_pusht"),
        ] {
            let text = toml::to_string(&MethodSettings::of(task)).unwrap();
            std::fs::write(format!("{dir}/{name}.toml"), text).unwrap();
        }
    }
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let layers = [(text, path.display().to_string())];
        let args = MethodArgs::default();
        let ok = [Task::Maze, Task::PushT]
            .iter()
            .any(|&t| args.resolve_layers(t, &layers).is_ok());
        assert!(ok, "{} resolves for neither task", path.display());
        n += 1;
    }
    assert!(n >= 7, "{n} seeds");
}

#[test]
fn a_run_records_guideds_settings_only_for_guided() {
    let a = MethodSettings::pusht();
    let mut b = a.clone();
    b.guided.step_size = 3.0;
    for method in ["policy", "planner", "ipso", "phr"] {
        let rec = a.record_for(method);
        assert!(rec.get("guided").is_none(), "{method}: {rec}");
        assert_eq!(rec["ipso"]["cem"]["population"], 256);
        assert_eq!(rec, b.record_for(method), "{method}");
    }
    assert_eq!(a.record_for("guided")["guided"]["step_size"], 10.0);
    assert_ne!(a.record_for("guided"), b.record_for("guided"));
    // Every other setting still counts.
    let mut c = a.clone();
    c.phr_samples = 32;
    assert_ne!(a.record_for("ipso"), c.record_for("ipso"));
}
