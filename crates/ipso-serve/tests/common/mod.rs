//! Shared by the API tests: a server on port 0 over the shipped maze policy (or a slow stub
//! controller), and a raw HTTP/1.1 client over loopback (no client library needed).

#![allow(dead_code)]

use ipso_envs::maze::ObstacleSet;
use ipso_envs::maze::{Cell, MazeLayout};
use ipso_envs::pusht::Obstacle;
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_serve::{
    ControllerFactory, Limits, Preset, PushTControllerFactory, PushTSetup, ServeConfig,
};
use ipso_steer::controller::{Context, Controller, Decision, PolicyController};
use ipso_steer::guided::{GuidedConfig, GuidedController};
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use ipso_steer::phr::PhrController;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// The shipped maze policy, loaded once per test binary.
pub fn policy() -> Arc<DiffusionPolicy> {
    static POLICY: OnceLock<Arc<DiffusionPolicy>> = OnceLock::new();
    POLICY
        .get_or_init(|| {
            let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/maze");
            Arc::new(DiffusionPolicy::load(&dir).expect("models/maze loads"))
        })
        .clone()
}

/// The shipped PushT policy, loaded once per test binary.
pub fn pusht_policy() -> Arc<DiffusionPolicy> {
    static POLICY: OnceLock<Arc<DiffusionPolicy>> = OnceLock::new();
    POLICY
        .get_or_init(|| {
            let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/pusht");
            Arc::new(DiffusionPolicy::load(&dir).expect("models/pusht loads"))
        })
        .clone()
}

/// PushT: the shipped policy for `policy`, a [`Slow`] stand-in (50 ms a call) for `ipso`
/// (the real IPSO needs the CLI's dynamics model and takes a second a call).
pub fn pusht_setup() -> PushTSetup {
    let policy = pusht_policy();
    let controllers: PushTControllerFactory = Arc::new(
        move |method: &str, _: &[Obstacle]| -> Result<Box<dyn Controller>, String> {
            Ok(match method {
                "policy" => Box::new(PolicyController::new(policy.clone())),
                _ => Box::new(Slow(Duration::from_millis(50))),
            })
        },
    );
    PushTSetup {
        obs_steps: pusht_policy().meta.obs_steps,
        controllers,
    }
}

/// The methods at the evaluation's default settings, as `ipso eval maze` builds them.
pub fn real_controllers() -> ControllerFactory {
    let policy = policy();
    let layout = MazeLayout::large();
    Arc::new(
        move |method: &str, cells: &[Cell]| -> Result<Box<dyn Controller>, String> {
            let cost = MazeObstacleCost::new(&layout, cells.iter().copied());
            let c: Box<dyn Controller> = match method {
                "policy" => Box::new(PolicyController::new(policy.clone())),
                "phr" => Box::new(PhrController::new(policy.clone(), cost, 10)),
                "guided" => Box::new(GuidedController::new(
                    policy.clone(),
                    ObstacleSet::from_cells(cells.iter().copied()),
                    GuidedConfig::default(),
                )),
                "ipso" => Box::new(IpsoController::new(
                    policy.clone(),
                    cost,
                    IpsoConfig::default(),
                    Objective::Ipso,
                )?),
                other => return Err(format!("unknown method {other}")),
            };
            Ok(c)
        },
    )
}

/// A controller that stands still, taking `delay` per call: a run that lasts until stopped.
pub struct Slow(pub Duration);

impl Controller for Slow {
    fn name(&self) -> &str {
        "slow"
    }
    fn decide(&mut self, _: Context<'_>) -> Result<Decision, PolicyError> {
        std::thread::sleep(self.0);
        Ok(Decision {
            actions: vec![0.0; 16],
            samples: Vec::new(),
            planned: true,
        })
    }
}

/// Every method a [`Slow`] controller of 50 ms per call.
pub fn slow_controllers() -> ControllerFactory {
    Arc::new(
        |_: &str, _: &[Cell]| -> Result<Box<dyn Controller>, String> {
            Ok(Box::new(Slow(Duration::from_millis(50))))
        },
    )
}

/// Start a server on 127.0.0.1, port 0, in the current runtime.
pub async fn start(controllers: ControllerFactory, limits: Limits) -> SocketAddr {
    let config = ServeConfig {
        layout: MazeLayout::large(),
        obs_steps: policy().meta.obs_steps,
        controllers,
        preset: Preset {
            start: (5, 2),
            goal: (4, 6),
            obstacles: vec![(3, 2)],
        },
        pusht: Some(pusht_setup()),
        limits,
    };
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(ipso_serve::serve(listener, config));
    addr
}

/// A response: status, headers (lowercase names) and the de-chunked body.
pub struct Reply {
    pub status: u16,
    pub head: String,
    pub body: String,
}

/// Send one request (`Connection: close`) and read the whole response.
pub async fn request(addr: SocketAddr, method: &str, path: &str, body: &[u8]) -> Reply {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).await.unwrap();
    // The server may answer (413) before the whole body is sent and close: not an error here.
    let _ = s.write_all(body).await;
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw).await;
    parse_reply(&raw)
}

/// Split a raw response into status, head and body (de-chunked when chunked).
pub fn parse_reply(raw: &[u8]) -> Reply {
    let text = String::from_utf8_lossy(raw).to_string();
    let (head, rest) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let head = head.to_ascii_lowercase();
    let body = if head.contains("transfer-encoding: chunked") {
        dechunk(rest)
    } else {
        rest.to_string()
    };
    Reply { status, head, body }
}

fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let Ok(n) = usize::from_str_radix(size.trim(), 16) else {
            break;
        };
        if n == 0 || rest.len() < n {
            out.push_str(&rest[..n.min(rest.len())]);
            break;
        }
        out.push_str(&rest[..n]);
        s = rest[n..].strip_prefix("\r\n").unwrap_or(&rest[n..]);
    }
    out
}

/// The server-sent events of a body: (name, JSON data), keep-alive comments left out.
pub fn events(body: &str) -> Vec<(String, serde_json::Value)> {
    body.split("\n\n")
        .filter_map(|block| {
            let mut name = None;
            let mut data = String::new();
            for line in block.lines() {
                if let Some(n) = line.strip_prefix("event:") {
                    name = Some(n.trim().to_string());
                } else if let Some(d) = line.strip_prefix("data:") {
                    data.push_str(d.trim());
                }
            }
            Some((name?, serde_json::from_str(&data).ok()?))
        })
        .collect()
}

/// A run request body.
pub fn run_body(client: &str, methods: &[&str], obstacles: &[[i64; 2]], max_steps: u64) -> Vec<u8> {
    serde_json::json!({
        "client": client, "start": [5, 2], "goal": [4, 6], "obstacles": obstacles,
        "methods": methods, "max_steps": max_steps,
    })
    .to_string()
    .into_bytes()
}

/// Open runs, from `GET /api/status`.
pub async fn active_runs(addr: SocketAddr) -> u64 {
    let r = request(addr, "GET", "/api/status", b"").await;
    let v: serde_json::Value = serde_json::from_str(&r.body).unwrap();
    v["active_runs"].as_u64().unwrap()
}
