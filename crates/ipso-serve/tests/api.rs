//! The API refuses bad input: each malformed request gets a 4xx with a JSON message, never a
//! 5xx, and the server answers normally afterwards.

mod common;

use common::{request, slow_controllers, start};
use ipso_envs::pusht::{PushT, PushTParams};
use ipso_serve::Limits;

/// Requests that must be refused: what each tests, its method, path and body.
fn malformed() -> Vec<(&'static str, &'static str, String, String)> {
    let mut all: Vec<_> = malformed_maze()
        .into_iter()
        .map(|(what, body)| (what, "POST", "/api/maze/run".to_string(), body))
        .collect();
    all.extend(
        malformed_pusht()
            .into_iter()
            .map(|(what, body)| (what, "POST", "/api/pusht/run".to_string(), body)),
    );
    for (what, query) in [
        ("PushT scene: seed not a number", "seed=abc"),
        ("PushT scene: seed beyond 32 bits", "seed=99999999999"),
        ("PushT scene: unknown query", "colour=red"),
    ] {
        all.push((what, "GET", format!("/api/pusht?{query}"), String::new()));
    }
    all
}

/// Bodies of `POST /api/pusht/run` that must be refused.
fn malformed_pusht() -> Vec<(&'static str, String)> {
    let ok = |k: &str, v: &str| {
        let mut m = serde_json::json!({
            "client": "t", "seed": 0, "obstacle": { "center": [400, 100], "radius": 20 },
            "methods": ["policy"],
        });
        m[k] = serde_json::from_str(v).unwrap();
        m.to_string()
    };
    // A disc centred inside the block's crossbar at reset seed 0.
    let mut env = PushT::new(PushTParams::default());
    env.try_reset(0).unwrap();
    let c = env.block_pose().apply([0.0, 15.0]);
    let on_block = format!("{{\"center\": [{}, {}], \"radius\": 20}}", c[0], c[1]);
    vec![
        ("PushT: seed beyond 32 bits", ok("seed", "4294967296")),
        ("PushT: seed negative", ok("seed", "-1")),
        (
            "PushT: seed missing",
            r#"{"client":"t","methods":["policy"]}"#.into(),
        ),
        (
            "PushT: obstacle outside the world",
            ok("obstacle", r#"{"center": [900, 100]}"#),
        ),
        (
            "PushT: obstacle radius huge",
            ok("obstacle", r#"{"center": [400, 100], "radius": 1e9}"#),
        ),
        (
            "PushT: obstacle radius negative",
            ok("obstacle", r#"{"center": [400, 100], "radius": -3}"#),
        ),
        (
            "PushT: obstacle centre a string",
            ok("obstacle", r#"{"center": "middle"}"#),
        ),
        ("PushT: obstacle on the block", ok("obstacle", &on_block)),
        ("PushT: a maze-only method", ok("methods", "[\"phr\"]")),
        ("PushT: max_steps past the limit", ok("max_steps", "301")),
        ("PushT: unknown field", ok("goal", "[1, 2]")),
    ]
}

/// Bodies of `POST /api/maze/run` that must be refused, with what each tests.
fn malformed_maze() -> Vec<(&'static str, String)> {
    let ok = |k: &str, v: &str| {
        let mut m = serde_json::json!({
            "client": "t", "start": [5, 2], "goal": [4, 6], "obstacles": [[3, 2]],
            "methods": ["policy"],
        });
        m[k] = serde_json::from_str(v).unwrap();
        m.to_string()
    };
    let many: Vec<[i64; 2]> = (0..17).map(|i| [1, i % 10 + 1]).collect();
    let huge = "x".repeat(40_000);
    vec![
        ("empty body", String::new()),
        ("not JSON", "hello".into()),
        (
            "truncated JSON",
            "{\"client\": \"t\", \"start\": [5,".into(),
        ),
        ("JSON array", "[1, 2, 3]".into()),
        ("JSON null", "null".into()),
        (
            "missing start",
            r#"{"client":"t","goal":[4,6],"methods":["policy"]}"#.into(),
        ),
        (
            "missing methods",
            r#"{"client":"t","start":[5,2],"goal":[4,6]}"#.into(),
        ),
        ("unknown field", ok("colour", "\"red\"")),
        ("start out of range", ok("start", "[99, 2]")),
        ("start negative", ok("start", "[-1, 2]")),
        ("start in a wall", ok("start", "[0, 0]")),
        ("goal out of range", ok("goal", "[4, 1000000]")),
        ("goal in a wall", ok("goal", "[0, 5]")),
        ("start equals goal", ok("goal", "[5, 2]")),
        ("start of three numbers", ok("start", "[5, 2, 1]")),
        ("start a string", ok("start", "\"5,2\"")),
        ("start floats", ok("start", "[5.5, 2]")),
        ("start beyond i64", ok("start", "[1e30, 2]")),
        ("obstacle in a wall", ok("obstacles", "[[0, 0]]")),
        (
            "obstacle out of range",
            ok("obstacles", "[[3, 2], [50, 50]]"),
        ),
        ("obstacle on the start", ok("obstacles", "[[5, 2]]")),
        ("obstacle twice", ok("obstacles", "[[3, 2], [3, 2]]")),
        ("obstacles not a list", ok("obstacles", "7")),
        (
            "too many obstacles",
            ok("obstacles", &serde_json::to_string(&many).unwrap()),
        ),
        ("unknown method", ok("methods", "[\"teleport\"]")),
        ("no methods", ok("methods", "[]")),
        ("method twice", ok("methods", "[\"ipso\", \"ipso\"]")),
        ("method a number", ok("methods", "[3]")),
        ("huge max_steps", ok("max_steps", "1000000000000")),
        ("zero max_steps", ok("max_steps", "0")),
        ("negative max_steps", ok("max_steps", "-5")),
        ("seed a string", ok("seed", "\"zero\"")),
        ("client empty", ok("client", "\"\"")),
        ("client with spaces", ok("client", "\"a b\"")),
        (
            "client too long",
            ok("client", &format!("\"{}\"", "a".repeat(65))),
        ),
        ("elites not a boolean", ok("elites", "\"yes\"")),
        ("oversized body", format!("{{\"client\": \"{huge}\"}}")),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_malformed_request_gets_a_4xx_with_a_message() {
    let addr = start(slow_controllers(), Limits::default()).await;
    let cases = malformed();
    assert!(cases.len() >= 30, "{} cases", cases.len());
    for (what, method, path, body) in &cases {
        let r = request(addr, method, path, body.as_bytes()).await;
        assert!(
            (400..500).contains(&r.status),
            "{what}: status {} body {}",
            r.status,
            r.body
        );
        let v: serde_json::Value = serde_json::from_str(&r.body)
            .unwrap_or_else(|e| panic!("{what}: body is not JSON ({e}): {}", r.body));
        let msg = v["error"].as_str().unwrap_or("");
        assert!(!msg.is_empty(), "{what}: no message in {}", r.body);
    }
    eprintln!(
        "{} malformed requests, each a 4xx with a message",
        cases.len()
    );
    // The bodies the cases alter, unaltered (one step), are accepted: each case is refused
    // for the field it changes.
    for (path, base) in [
        (
            "/api/maze/run",
            r#"{"client":"t","start":[5,2],"goal":[4,6],"obstacles":[[3,2]],"methods":["policy"],"max_steps":1}"#,
        ),
        (
            "/api/pusht/run",
            r#"{"client":"t","seed":0,"obstacle":{"center":[400,100],"radius":20},"methods":["policy"],"max_steps":1}"#,
        ),
    ] {
        let r = request(addr, "POST", path, base.as_bytes()).await;
        assert_eq!(r.status, 200, "{path}: {}", r.body);
        assert!(r.body.contains("event: end"), "{path}: {}", r.body);
    }
    // Still serving, nothing left open.
    assert_eq!(request(addr, "GET", "/api/maze", b"").await.status, 200);
    assert_eq!(common::active_runs(addr).await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn routes_and_methods() {
    let addr = start(slow_controllers(), Limits::default()).await;
    let page = request(addr, "GET", "/", b"").await;
    assert_eq!(page.status, 200);
    assert!(page.head.contains("text/html"));
    assert!(page.body.contains("<canvas"));
    assert_eq!(request(addr, "GET", "/app.js", b"").await.status, 200);
    assert_eq!(request(addr, "GET", "/style.css", b"").await.status, 200);
    let maze = request(addr, "GET", "/api/maze", b"").await;
    let v: serde_json::Value = serde_json::from_str(&maze.body).unwrap();
    assert_eq!(v["rows"], 9);
    assert_eq!(v["grid"].as_array().map(Vec::len), Some(9));
    assert_eq!(v["preset"]["start"], serde_json::json!([5, 2]));
    let pusht = request(addr, "GET", "/api/pusht?seed=3", b"").await;
    assert_eq!(pusht.status, 200, "{}", pusht.body);
    let v: serde_json::Value = serde_json::from_str(&pusht.body).unwrap();
    assert_eq!(v["seed"], 3);
    assert_eq!(
        v["block"].as_array().map(Vec::len),
        Some(2),
        "two boxes of the T"
    );
    assert!(v["obstacle"]["center"].is_array(), "{}", pusht.body);
    for (method, path, want) in [
        ("GET", "/nothing", 404),
        ("GET", "/api/maze/run", 405),
        ("DELETE", "/api/maze", 405),
        ("PUT", "/", 405),
        ("GET", "/api/pusht/run", 405),
    ] {
        let r = request(addr, method, path, b"").await;
        assert_eq!(r.status, want, "{method} {path}");
        assert!(r.body.contains("error"), "{method} {path}: {}", r.body);
    }
}
