//! Runs end to end: the Figure-1 scene streams to its end (the policy hits the obstacle, IPSO
//! reaches the goal, CEM's elites sent on request), a PushT run streams its states to its
//! end, 20 concurrent clients all finish, one run per client, and a client that goes away
//! frees its run (maze and PushT).

mod common;

use common::{active_runs, events, parse_reply, policy, real_controllers, request, run_body};
use common::{slow_controllers, start};
use ipso_serve::Limits;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// The end events of a run's body, by method: (success, reason).
fn outcomes(body: &str) -> Vec<(String, bool, Option<String>)> {
    events(body)
        .into_iter()
        .filter(|(n, _)| n == "end")
        .map(|(_, v)| {
            let reason = v["reason"].as_str().map(str::to_string);
            (
                v["method"].as_str().unwrap().to_string(),
                v["success"].as_bool().unwrap(),
                reason,
            )
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn figure1_scene_streams_to_its_end() {
    let _ = policy();
    let addr = start(real_controllers(), Limits::default()).await;
    let body = serde_json::json!({
        "client": "fig1", "start": [5, 2], "goal": [4, 6], "obstacles": [[3, 2]],
        "methods": ["policy", "ipso"], "elites": true,
    })
    .to_string()
    .into_bytes();
    let r = request(addr, "POST", "/api/maze/run", &body).await;
    assert_eq!(r.status, 200, "{}", r.body);
    assert!(r.head.contains("text/event-stream"));
    let ev = events(&r.body);
    let steps = ev
        .iter()
        .filter(|(n, v)| n == "step" && v["method"] == "ipso")
        .count();
    let calls: Vec<_> = ev
        .iter()
        .filter(|(n, v)| n == "call" && v["method"] == "ipso")
        .collect();
    assert!(
        calls.iter().any(|(_, v)| v["planned"] == true),
        "IPSO never planned"
    );
    for (_, v) in &calls {
        let elites = v["elites"].as_array().map_or(0, Vec::len);
        if v["planned"] == true {
            assert!(
                (1..=8).contains(&elites),
                "a planned call with {elites} elites"
            );
            let first = &v["elites"][0];
            assert_eq!(first[0], v["pos"], "an elite starts where the call decided");
            assert!(first.as_array().unwrap().len() > 2);
        } else {
            assert_eq!(elites, 0, "elites sent with a call that did not plan");
        }
    }
    assert_eq!(ev.last().map(|(n, _)| n.as_str()), Some("done"));
    let out = outcomes(&r.body);
    assert_eq!(out.len(), 2, "{out:?}");
    assert_eq!(
        out[0],
        ("policy".into(), false, Some("obstacle".into())),
        "{out:?}"
    );
    assert_eq!((out[1].0.as_str(), out[1].1), ("ipso", true), "{out:?}");
    let end = ev
        .iter()
        .find(|(n, v)| n == "end" && v["method"] == "ipso")
        .unwrap();
    assert_eq!(end.1["steps"].as_u64(), Some(steps as u64));
    assert_eq!(active_runs(addr).await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_concurrent_clients_all_finish() {
    let _ = policy();
    let limits = Limits::default();
    let addr = start(real_controllers(), limits).await;
    let started = Instant::now();
    let mut tasks = Vec::new();
    for i in 0..20 {
        tasks.push(tokio::spawn(async move {
            let body = run_body(&format!("client-{i}"), &["policy"], &[[3, 2]], 24);
            request(addr, "POST", "/api/maze/run", &body).await
        }));
    }
    let mut finished = 0;
    for t in tasks {
        let r = tokio::time::timeout(Duration::from_secs(120), t)
            .await
            .expect("a client did not finish in 120 s")
            .unwrap();
        assert_eq!(r.status, 200, "{}", r.body);
        let ev = events(&r.body);
        assert!(ev.iter().all(|(n, _)| n != "error"), "{}", r.body);
        assert_eq!(ev.last().map(|(n, _)| n.as_str()), Some("done"));
        assert_eq!(outcomes(&r.body).len(), 1);
        finished += 1;
    }
    assert_eq!(finished, 20);
    eprintln!(
        "20 concurrent clients finished in {:.2} s",
        started.elapsed().as_secs_f64()
    );
    assert_eq!(active_runs(addr).await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pusht_run_streams_its_states_to_its_end() {
    let addr = start(slow_controllers(), Limits::default()).await;
    let scene = request(addr, "GET", "/api/pusht?seed=5", b"").await;
    let scene: serde_json::Value = serde_json::from_str(&scene.body).unwrap();
    let body = serde_json::json!({
        "client": "p", "seed": 5, "obstacle": scene["obstacle"], "methods": ["policy"],
        "max_steps": 16,
    });
    let r = request(addr, "POST", "/api/pusht/run", body.to_string().as_bytes()).await;
    assert_eq!(r.status, 200, "{}", r.body);
    let ev = events(&r.body);
    let names: Vec<&str> = ev.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names.first(), Some(&"begin"), "{names:?}");
    assert_eq!(names.last(), Some(&"done"), "{names:?}");
    let steps: Vec<_> = ev
        .iter()
        .filter(|(n, _)| n == "step")
        .map(|(_, v)| v)
        .collect();
    let end = &ev.iter().find(|(n, _)| n == "end").expect("an end event").1;
    assert_eq!(end["steps"].as_u64(), Some(steps.len() as u64));
    assert!(
        !steps.is_empty() && steps.len() <= 16,
        "{} steps",
        steps.len()
    );
    let begin = &ev[0].1;
    let last = steps.last().unwrap();
    assert_ne!(last["agent"], begin["agent"], "the agent never moved");
    assert_eq!(last["block"].as_array().map(Vec::len), Some(2));
    let cov = last["coverage"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&cov));
    assert_eq!(end["final_coverage"].as_f64(), Some(cov));
    assert_eq!(active_runs(addr).await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dropped_pusht_client_frees_its_run() {
    let addr = start(slow_controllers(), Limits::default()).await;
    let body = serde_json::json!({ "client": "q", "seed": 1, "methods": ["ipso"] }).to_string();
    let conn = open_raw(addr, "/api/pusht/run", body.as_bytes()).await;
    assert_eq!(active_runs(addr).await, 1);
    drop(conn);
    let t0 = Instant::now();
    while active_runs(addr).await > 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the dropped PushT run was not freed"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Open a run on a raw connection and read until its first call event.
async fn open_run(addr: std::net::SocketAddr, client: &str) -> TcpStream {
    open_raw(
        addr,
        "/api/maze/run",
        &run_body(client, &["ipso"], &[], 380),
    )
    .await
}

/// POST `body` to `path` on a raw connection and read until the first call event.
async fn open_raw(addr: std::net::SocketAddr, path: &str, body: &[u8]) -> TcpStream {
    open_until(addr, path, body, "event: call").await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_leaves_while_queued_is_freed_at_once() {
    let limits = Limits {
        max_computing: 1,
        ..Limits::default()
    };
    let addr = start(slow_controllers(), limits).await;
    let running = open_run(addr, "first").await;
    // The second run waits for the only worker: its response has begun, no event yet.
    let body = run_body("second", &["ipso"], &[], 380);
    let queued = open_until(addr, "/api/maze/run", &body, "\r\n\r\n").await;
    assert_eq!(active_runs(addr).await, 2);
    drop(queued);
    let t0 = Instant::now();
    while active_runs(addr).await > 1 {
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "the queued run was not freed"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    drop(running);
}

/// POST `body` to `path` on a raw connection and read until `marker` has arrived.
async fn open_until(
    addr: std::net::SocketAddr,
    path: &str,
    body: &[u8],
    marker: &str,
) -> TcpStream {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST {path} HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).await.unwrap();
    s.write_all(body).await.unwrap();
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    while !String::from_utf8_lossy(&seen).contains(marker) {
        let n = s.read(&mut buf).await.unwrap();
        assert!(n > 0, "closed early: {}", String::from_utf8_lossy(&seen));
        seen.extend_from_slice(&buf[..n]);
    }
    assert_eq!(parse_reply(&seen).status, 200);
    s
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_run_per_client_and_a_dropped_client_frees_its_run() {
    let addr = start(slow_controllers(), Limits::default()).await;
    let conn = open_run(addr, "alice").await;
    assert_eq!(active_runs(addr).await, 1);
    let again = request(
        addr,
        "POST",
        "/api/maze/run",
        &run_body("alice", &["ipso"], &[], 380),
    )
    .await;
    assert_eq!(again.status, 409, "{}", again.body);
    assert!(again.body.contains("one at a time"));
    drop(conn);
    let t0 = Instant::now();
    while active_runs(addr).await > 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the dropped run was not freed"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    eprintln!(
        "run freed {:.0} ms after the client went away",
        t0.elapsed().as_secs_f64() * 1e3
    );
    let conn = open_run(addr, "alice").await;
    drop(conn);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn runs_are_bounded_over_all_clients() {
    let limits = Limits {
        max_runs: 2,
        ..Limits::default()
    };
    let addr = start(slow_controllers(), limits).await;
    let a = open_run(addr, "a").await;
    let b = open_run(addr, "b").await;
    let c = request(
        addr,
        "POST",
        "/api/maze/run",
        &run_body("c", &["ipso"], &[], 380),
    )
    .await;
    assert_eq!(c.status, 429, "{}", c.body);
    drop((a, b));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_past_its_time_limit_ends_with_an_error() {
    let limits = Limits {
        max_run_s: 0.3,
        ..Limits::default()
    };
    let addr = start(slow_controllers(), limits).await;
    let r = request(
        addr,
        "POST",
        "/api/maze/run",
        &run_body("z", &["policy"], &[], 380),
    )
    .await;
    let ev = events(&r.body);
    assert!(
        ev.iter()
            .any(|(n, v)| n == "error" && v["message"].as_str().unwrap().contains("time limit")),
        "{}",
        r.body
    );
    assert_eq!(ev.last().map(|(n, _)| n.as_str()), Some("done"));
    assert_eq!(active_runs(addr).await, 0);
}
