//! The PushT view's routes: a reset seed's scene (`GET /api/pusht?seed=N`) and runs
//! (`POST /api/pusht/run`): Policy and IPSO from that reset with the client's obstacle disc,
//! every controller call and step (agent, block, coverage) sent as it happens. IPSO replans
//! take about a second each on a CPU, so a run is bounded in steps and stops between calls or
//! steps once its client has gone.

use crate::api::{check_client, check_methods, check_steps, parse};
use crate::config::{PUSHT_METHODS, PushTSetup, ServeConfig};
use crate::error::ApiError;
use crate::run::{AppState, Deadline, Emit, RunResponse, open_run, read_body};
use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{RawQuery, State};
use axum::http::StatusCode;
use ipso_envs::pusht::{Obstacle, ObstacleSampler, Pose, PushT, PushTParams};
use ipso_eval::pusht::{
    PolicyInput, PushTEvent, PushTRunOptions, PushTTrial, run_pusht_trial_observed,
};
use serde::Deserialize;
use serde_json::{Value, json};
use std::sync::Arc;

/// Smallest and largest obstacle radius, pixels.
const RADIUS: (f64, f64) = (5.0, 80.0);

/// The body of `POST /api/pusht/run`, as sent.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushTRequest {
    /// The page's id; one run at a time per id (shared with maze runs).
    pub client: String,
    /// Reset seed (0 to 2^32 − 1).
    pub seed: u64,
    /// The obstacle disc, if any.
    #[serde(default)]
    pub obstacle: Option<DiscRequest>,
    /// Methods to run one after another (names from [`PUSHT_METHODS`]).
    pub methods: Vec<String>,
    /// Step limit of each trial (default and most: the server's limit).
    #[serde(default)]
    pub max_steps: Option<u64>,
}

/// An obstacle disc as sent: centre and radius, pixels.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiscRequest {
    /// Centre (x, y).
    pub center: [f64; 2],
    /// Radius (default 20, the protocol's).
    #[serde(default)]
    pub radius: Option<f64>,
}

/// A checked PushT run request.
#[derive(Debug, Clone, PartialEq)]
pub struct PushTRun {
    /// The client's id.
    pub client: String,
    /// Reset seed.
    pub seed: u32,
    /// The obstacle, clear of the agent and the block at the reset.
    pub obstacle: Option<Obstacle>,
    /// Methods, distinct and known.
    pub methods: Vec<&'static str>,
    /// Step limit of each trial.
    pub max_steps: usize,
}

fn reset_seed(seed: u64) -> Result<u32, ApiError> {
    u32::try_from(seed)
        .map_err(|_| ApiError::invalid(format!("seed {seed}: a reset seed is 0 to {}", u32::MAX)))
}

/// Check a PushT request: seed in range, the disc inside the world, of a sane radius and off
/// the agent and the block at the reset.
pub fn validate_pusht(req: PushTRequest, most_steps: usize) -> Result<PushTRun, ApiError> {
    check_client(&req.client)?;
    let seed = reset_seed(req.seed)?;
    let params = PushTParams::default();
    let obstacle = match req.obstacle {
        None => None,
        Some(d) => {
            let radius = d.radius.unwrap_or(ObstacleSampler::default().radius);
            let size = params.world_size;
            let [x, y] = d.center;
            if !(x.is_finite()
                && y.is_finite()
                && (0.0..=size).contains(&x)
                && (0.0..=size).contains(&y))
            {
                return Err(ApiError::invalid(format!(
                    "obstacle centre [{x}, {y}] is outside the world (0 to {size} px)"
                )));
            }
            if !(RADIUS.0..=RADIUS.1).contains(&radius) {
                return Err(ApiError::invalid(format!(
                    "obstacle radius {radius}: must be {} to {} px",
                    RADIUS.0, RADIUS.1
                )));
            }
            let o = Obstacle {
                center: [x, y],
                radius,
            };
            let mut env = PushT::new(params.clone());
            env.set_obstacles(vec![o]);
            env.try_reset(seed as u64)
                .map_err(|e| ApiError::invalid(e.to_string()))?;
            if env.touches_obstacle() {
                return Err(ApiError::invalid(
                    "the obstacle touches the agent or the block at the start; drag it clear",
                ));
            }
            Some(o)
        }
    };
    Ok(PushTRun {
        client: req.client,
        seed,
        obstacle,
        methods: check_methods(&req.methods, &PUSHT_METHODS)?,
        max_steps: check_steps(req.max_steps, most_steps)?,
    })
}

/// The T's two boxes at `pose`, as `[[x, y] × 4] × 2`.
fn boxes(pose: &Pose) -> Value {
    json!(pose.t_boxes())
}

fn setup(config: &ServeConfig) -> Result<&PushTSetup, ApiError> {
    config.pusht.as_ref().ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            "this server runs without the PushT view (its policy or dynamics model did not load)",
        )
    })
}

/// `GET /api/pusht?seed=N`: the scene at reset seed N (default 0), the protocol's obstacle
/// for it, the methods and limits.
pub async fn info(
    State(st): State<Arc<AppState>>,
    RawQuery(query): RawQuery,
) -> Result<Json<Value>, ApiError> {
    setup(&st.config)?;
    let mut seed = 0;
    for pair in query
        .as_deref()
        .unwrap_or("")
        .split('&')
        .filter(|p| !p.is_empty())
    {
        match pair.split_once('=') {
            Some(("seed", v)) => {
                let n: u64 = v.parse().map_err(|_| {
                    ApiError::bad(format!(
                        "seed `{}`: not a whole number",
                        v.chars().take(24).collect::<String>()
                    ))
                })?;
                seed = reset_seed(n)?;
            }
            _ => {
                let shown: String = pair.chars().take(24).collect();
                return Err(ApiError::bad(format!(
                    "unknown query `{shown}` (only seed=N)"
                )));
            }
        }
    }
    let params = PushTParams::default();
    let mut env = PushT::new(params.clone());
    env.try_reset(seed as u64)
        .map_err(|e| ApiError::invalid(e.to_string()))?;
    let (agent, _) = env.agent();
    let block = env.block_pose();
    let goal = env.goal();
    let sampler = ObstacleSampler::default();
    let obstacle = sampler
        .sample(seed as u64, agent, params.agent_radius, &block, &goal)
        .ok();
    Ok(Json(json!({
        "seed": seed,
        "world_size": params.world_size,
        "agent_radius": params.agent_radius,
        "agent": agent,
        "block": boxes(&block),
        "goal": boxes(&goal),
        "coverage": env.observe().coverage,
        "success_threshold": params.success_threshold,
        "obstacle": obstacle,
        "methods": PUSHT_METHODS,
        "limits": { "max_steps": st.config.limits.max_pusht_steps, "radius": [RADIUS.0, RADIUS.1] },
    })))
}

/// `POST /api/pusht/run`: validate, take the client's slot, stream the run's events.
pub async fn run(
    State(st): State<Arc<AppState>>,
    body: Result<Bytes, BytesRejection>,
) -> Result<RunResponse, ApiError> {
    setup(&st.config)?;
    let body = read_body(&st, body)?;
    let run = validate_pusht(parse(&body)?, st.config.limits.max_pusht_steps)?;
    let client = run.client.clone();
    open_run(&st, &client, move |config, emit| {
        compute(config, &run, emit)
    })
}

/// Run each method of `run` in turn from the same reset, sending its events.
fn compute(config: &ServeConfig, run: &PushTRun, emit: &Emit) {
    let Some(setup) = config.pusht.as_ref() else {
        return;
    };
    let mut deadline = Deadline::new(config.limits.max_run_s);
    let trial = PushTTrial {
        index: 0,
        env_seed: run.seed,
        obstacle: run.obstacle,
    };
    let opts = PushTRunOptions {
        obs_steps: setup.obs_steps,
        input: PolicyInput::Keypoints,
        seed: 0,
        keep_scenes: false,
    };
    let obstacles: Vec<Obstacle> = run.obstacle.into_iter().collect();
    for &method in &run.methods {
        let fail =
            |message: String| emit.send("error", json!({ "method": method, "message": message }));
        let params = PushTParams {
            max_steps: run.max_steps,
            ..PushTParams::default()
        };
        let mut env = PushT::new(params);
        let mut ctrl = match (setup.controllers)(method, &obstacles) {
            Ok(c) => c,
            Err(e) => {
                let _ = fail(e);
                return;
            }
        };
        if let Err(e) = env.try_reset(run.seed as u64) {
            let _ = fail(e.to_string());
            return;
        }
        let begin = json!({
            "method": method, "seed": run.seed, "obstacle": run.obstacle,
            "agent": env.agent().0, "block": boxes(&env.block_pose()), "goal": boxes(&env.goal()),
            "coverage": env.observe().coverage, "max_steps": run.max_steps,
        });
        if emit.send("begin", begin).is_err() {
            return;
        }
        let mut observe = |e: PushTEvent| {
            let sent = match e {
                PushTEvent::Call { index, wall_s, planned } => emit.send(
                    "call",
                    json!({ "method": method, "index": index, "wall_s": wall_s, "planned": planned }),
                ),
                PushTEvent::Step { index, scene, coverage } => emit.send(
                    "step",
                    json!({ "method": method, "index": index, "agent": scene.agent,
                            "block": boxes(&scene.block), "coverage": coverage }),
                ),
            };
            deadline.check(sent)
        };
        let t0 = std::time::Instant::now();
        let outcome =
            run_pusht_trial_observed(&mut env, &trial, ctrl.as_mut(), &opts, &mut observe).map(
                |done| {
                    done.map(|(r, _)| {
                    json!({
                        "method": method, "success": r.success, "reason": r.reason,
                        "contact": r.contact, "steps": r.steps, "replans": r.replans,
                        "planner_calls": r.planner_calls, "max_coverage": r.max_coverage,
                        "final_coverage": r.final_coverage, "wall_s": t0.elapsed().as_secs_f64(),
                    })
                })
                },
            );
        if !deadline.send_end(emit, method, outcome) {
            return;
        }
    }
}
