//! Tests of the method settings: files, overrides and refusals.

use super::*;

#[test]
fn files_and_overrides_resolve_and_bad_values_are_named() {
    let dir = std::env::temp_dir().join(format!("ipso-methods-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.toml");
    std::fs::write(
        &good,
        "phr_samples = 4\nsafety = 5.0\n[ipso]\nw_align = 20.0\nsample_pick = \"medoid\"\nfree_draws = true\nswitch_steps = 6\n[ipso.cem]\niterations = 3\nlocal_std = 0.02\n",
    )
    .unwrap();
    let args = MethodArgs {
        methods: Some(good),
        t_hat: Some(0.05),
        project_level: Some(0.4),
        redirected_samples: Some(16),
        commit_replans: Some(3),
        ipso_action_steps: Some(4),
        w_goal: Some(0.01),
        sample_pick: Some(parse_sample_pick("goal").unwrap()),
        policy_samples: Some(16),
        ..Default::default()
    };
    let m = args.resolve(Task::Maze).unwrap();
    assert_eq!((m.phr_samples, m.safety), (4, 5.0));
    assert_eq!(m.ipso.sample_pick, SamplePick::Goal, "the override wins");
    assert!(
        parse_sample_pick("best")
            .unwrap_err()
            .contains("first, aligned")
    );
    assert_eq!((m.ipso.free_draws, m.ipso.switch_steps), (true, 6));
    assert_eq!(m.ipso.w_align, 20.0);
    assert_eq!((m.ipso.cem.iterations, m.ipso.cem.local_std), (3, 0.02));
    assert_eq!(m.ipso.cem.population, 256, "unset keys keep their defaults");
    assert_eq!(m.ipso.alignment.noise_level, 0.05);
    assert_eq!(
        (m.ipso.project_level, m.ipso.project_plan_level),
        (0.4, 0.0)
    );
    assert_eq!((m.ipso.redirected_samples, m.ipso.commit_replans), (16, 3));
    assert_eq!(m.ipso.action_steps, 4);
    assert_eq!(m.ipso.w_goal, 0.01);
    assert_eq!(m.ipso.policy_samples, 16, "default 8");
    // PushT's redirects need distances in pixels, not the maze's default cells.
    let cells = MethodArgs {
        redirected_samples: Some(8),
        ..Default::default()
    };
    let err = cells.resolve(Task::PushT).unwrap_err().to_string();
    assert!(err.contains("ipso.redirect_distances"), "{err}");
    assert!(cells.resolve(Task::Maze).is_ok());
    // The swept agent check is PushT's: the maze's G is swept already.
    let swept = dir.join("swept.toml");
    std::fs::write(&swept, "swept_agent = true\n").unwrap();
    let swept = MethodArgs {
        methods: Some(swept),
        ..Default::default()
    };
    assert!(swept.resolve(Task::PushT).unwrap().swept_agent);
    let err = swept.resolve(Task::Maze).unwrap_err().to_string();
    assert!(err.contains("swept_agent"), "{err}");
    // So is the block safety; a negative one is refused.
    for (text, task, want) in [
        ("block_safety = 4.0\n", Task::PushT, None),
        ("block_safety = 4.0\n", Task::Maze, Some("PushT only")),
        ("block_safety = -1.0\n", Task::PushT, Some(">= 0")),
    ] {
        let f = dir.join("block.toml");
        std::fs::write(&f, text).unwrap();
        let got = MethodArgs {
            methods: Some(f),
            ..Default::default()
        }
        .resolve(task);
        match want {
            None => assert_eq!(got.unwrap().block_safety, 4.0),
            Some(w) => {
                let err = got.unwrap_err().to_string();
                assert!(err.contains("block_safety") && err.contains(w), "{err}");
            }
        }
    }
    // Another task keeps its own defaults under the same file.
    let p = MethodArgs {
        methods: args.methods.clone(),
        ..Default::default()
    }
    .resolve(Task::PushT)
    .unwrap();
    assert_eq!((p.margin, p.ipso.w_align), (10.0, 20.0));
    assert_eq!(p.ipso.sample_pick, SamplePick::Medoid, "the file's pick");
    assert_eq!(p.ipso.speeds, [8.0, 15.0]);
    for (text, needle) in [
        ("[ipso]\nw_algin = 1.0\n", "w_algin"),
        ("[ipso.cem]\nelites = 0\n", "cem.elites"),
        ("[ipso.cem]\nlocal_std = -0.1\n", "cem.local_std"),
        ("[ipso.alignment]\nnoise_level = 2.0\n", "noise_level"),
        ("[ipso]\nproject_level = 1.5\n", "ipso.project_level"),
        ("safety = -1.0\n", "safety"),
        ("[ipso]\npolicy_variants = 4\n", "ipso.variant_std"),
        ("[ipso]\nsample_pick = \"best\"\n", "sample_pick"),
        (
            "[ipso]\nproject_plan_level = -0.1\n",
            "ipso.project_plan_level",
        ),
        (
            "[ipso]\nredirect_distances = [0.0]\n",
            "ipso.redirect_distances",
        ),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, text).unwrap();
        let err = MethodArgs {
            methods: Some(p),
            ..Default::default()
        }
        .resolve(Task::Maze)
        .unwrap_err();
        assert!(format!("{err:#}").contains(needle), "{err:#}");
    }
    let err = MethodArgs {
        t_hat: Some(0.0),
        ..Default::default()
    }
    .resolve(Task::Maze)
    .unwrap_err();
    assert!(format!("{err:#}").contains("noise_level"), "{err:#}");
}

#[test]
fn options_left_off_are_not_written() {
    // Records of runs made before these options existed must still match.
    let text = toml::to_string(&MethodSettings::pusht()).unwrap();
    for key in [
        "safety",
        "sample_pick",
        "free_draws",
        "switch_steps",
        "lazy_draws",
    ] {
        assert!(!text.contains(key), "{key} in {text}");
    }
    let on = MethodSettings {
        safety: 5.0,
        ..MethodSettings::pusht()
    };
    assert!(toml::to_string(&on).unwrap().contains("safety = 5.0"));
}

#[test]
fn every_shipped_methods_file_resolves_for_its_task() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/methods");
    let mut counts = (0, 0);
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let task = if name.starts_with("maze_") {
            counts.0 += 1;
            Task::Maze
        } else if name.starts_with("pusht_") {
            counts.1 += 1;
            Task::PushT
        } else {
            panic!("{name}: a methods file is named after its task (maze_ or pusht_)");
        };
        let args = MethodArgs {
            methods: Some(path.clone()),
            ..Default::default()
        };
        args.resolve(task)
            .unwrap_or_else(|e| panic!("{name}: {e:#}"));
    }
    assert!(counts.0 > 0 && counts.1 > 0, "{counts:?}");
}
