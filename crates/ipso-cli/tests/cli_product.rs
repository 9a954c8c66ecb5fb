//! What a new user meets, through the binary on the shipped weights: the demos show the policy
//! failing where IPSO steers around the new obstacle, and a sharded table merged back gives the
//! results of a single run, byte for byte.

mod common;

use common::{root, scratch};

/// Run `ipso ARGS` from the workspace root: exit code, stdout, stderr.
fn ipso(args: &[&str]) -> (i32, String, String) {
    common::ipso_in(Some(&root()), args)
}

/// The printed line of `method` in a demo's output.
fn line_of<'a>(stdout: &'a str, method: &str) -> &'a str {
    stdout
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{method}:")))
        .unwrap_or_else(|| panic!("no line for {method} in\n{stdout}"))
}

#[test]
fn the_maze_demo_shows_the_policy_hitting_the_obstacle_and_ipso_reaching_the_goal() {
    let dir = scratch("demo");
    let png = dir.join("demo.png");
    let (code, out, err) = ipso(&["demo", "--out", png.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        line_of(&out, "policy").contains("failed (obstacle)"),
        "{out}"
    );
    assert!(line_of(&out, "ipso").contains("reached the goal"), "{out}");
    assert!(line_of(&out, "phr").contains("steps"), "{out}");
    let img = image::open(&png).expect("a PNG").to_rgb8();
    assert!(img.width() > 2 * img.height(), "three panels side by side");
}

#[test]
fn the_pusht_demo_writes_policy_and_ipso_side_by_side() {
    let dir = scratch("demo-pusht");
    let gif = dir.join("demo.gif");
    let (code, out, err) = ipso(&["demo", "pusht", "--out", gif.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        line_of(&out, "policy").contains("failed (obstacle)"),
        "{out}"
    );
    assert!(line_of(&out, "ipso").contains("reached the goal"), "{out}");
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    // The logical screen: two 256-pixel panels and a gap, 256 high.
    let (w, h) = (
        u16::from_le_bytes([bytes[6], bytes[7]]),
        u16::from_le_bytes([bytes[8], bytes[9]]),
    );
    assert_eq!((w, h), (516, 256));
}

#[test]
fn sharded_tables_merge_into_the_results_of_a_single_run() {
    let dir = scratch("shards");
    let path = |n: &str| dir.join(n).to_string_lossy().into_owned();
    let base = [
        "table",
        "maze",
        "--trials",
        "3",
        "--seeds",
        "11,12",
        "--obstacles",
        "horizon",
    ];
    let run = |extra: &[&str]| {
        let (code, _, err) = ipso(&[&base[..], extra].concat());
        assert_eq!(code, 0, "{err}");
    };
    run(&["--out", &path("single")]);
    run(&["--shard", "0/2", "--out", &path("a")]);
    run(&["--shard", "1/2", "--out", &path("b")]);
    run(&["--merge", &path("a"), &path("b"), "--out", &path("merged")]);
    let mut columns = 0;
    for seed in ["s11", "s12"] {
        for entry in std::fs::read_dir(dir.join("single").join(seed)).unwrap() {
            let col = entry.unwrap().path();
            let name = col.file_name().unwrap();
            let single = std::fs::read(col.join("results.jsonl")).unwrap();
            let merged = std::fs::read(
                dir.join("merged")
                    .join(seed)
                    .join(name)
                    .join("results.jsonl"),
            )
            .unwrap();
            assert_eq!(single, merged, "{seed}/{name:?}");
            assert_eq!(String::from_utf8_lossy(&single).lines().count(), 3);
            columns += 1;
        }
    }
    // Seven columns under the horizon protocol and the policy without obstacle, two seeds.
    assert_eq!(columns, 16);
    let table = |d: &str| std::fs::read_to_string(dir.join(d).join("table.json")).unwrap();
    assert_eq!(table("single"), table("merged"));
    // A shard's own table says which shard it is.
    assert!(
        std::fs::read_to_string(dir.join("a/table.md"))
            .unwrap()
            .contains("shard 0/2")
    );
    // A missing shard, a shard given twice and bad specs are refused.
    for (args, needle) in [
        (
            vec!["--merge", &path("a")][..].to_vec(),
            "1 of 2 shards given",
        ),
        (vec!["--merge", &path("a"), &path("a")], "given twice"),
        (vec!["--merge", &path("single")], "not a shard's run"),
    ] {
        let out = path("bad");
        let (code, _, err) = ipso(&[&base[..], &args[..], &["--out", &out]].concat());
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }
    for spec in ["2/2", "0/0", "x"] {
        let (code, _, err) = ipso(&[&base[..], &["--shard", spec]].concat());
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("is not a shard"), "{err}");
    }
}
