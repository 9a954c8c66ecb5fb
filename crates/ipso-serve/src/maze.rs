//! The maze view's routes: its layout and preset (`GET /api/maze`) and its runs
//! (`POST /api/maze/run`): each method's trial from the same start, every controller call
//! and step sent as it happens.

use crate::api::{MazeRun, parse, validate_maze};
use crate::config::{METHODS, ServeConfig};
use crate::error::ApiError;
use crate::run::{AppState, Deadline, Emit, RunResponse, open_run, read_body};
use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use ipso_envs::maze::{MazeEnv, MazeParams, Point};
use ipso_eval::maze::{MazeEvent, MazeRunOptions, MazeTrial, run_maze_trial_observed};
use serde_json::{Value, json};
use std::sync::Arc;

/// Most elite sequences sent with a planned call.
const ELITES_SENT: usize = 8;

/// `GET /api/maze`: the layout (one string per row, `#` wall), methods, preset and limits.
pub async fn info(State(st): State<Arc<AppState>>) -> Json<Value> {
    let c = &st.config;
    let grid: Vec<String> = (0..c.layout.rows() as i64)
        .map(|r| {
            (0..c.layout.cols() as i64)
                .map(|col| if c.layout.is_wall(r, col) { '#' } else { 'O' })
                .collect()
        })
        .collect();
    let p = &c.preset;
    Json(json!({
        "rows": c.layout.rows(),
        "cols": c.layout.cols(),
        "grid": grid,
        "methods": METHODS,
        "preset": {
            "start": [p.start.0, p.start.1],
            "goal": [p.goal.0, p.goal.1],
            "obstacles": p.obstacles.iter().map(|o| [o.0, o.1]).collect::<Vec<_>>(),
        },
        "limits": {
            "max_obstacles": c.limits.max_obstacles,
            "max_steps": c.limits.max_steps,
            "max_body_bytes": c.limits.max_body_bytes,
        },
    }))
}

/// `POST /api/maze/run`: validate, take the client's slot, stream the run's events.
pub async fn run(
    State(st): State<Arc<AppState>>,
    body: Result<Bytes, BytesRejection>,
) -> Result<RunResponse, ApiError> {
    let body = read_body(&st, body)?;
    let run = validate_maze(parse(&body)?, &st.config.layout, &st.config.limits)?;
    let client = run.client.clone();
    open_run(&st, &client, move |config, emit| {
        compute(config, &run, emit)
    })
}

fn cells(p: Point) -> Value {
    json!([p[0], p[1]])
}

/// Run each method of `run` in turn, sending its events; stops when the client has gone or
/// the run passes its time limit.
fn compute(config: &ServeConfig, run: &MazeRun, emit: &Emit) {
    let mut deadline = Deadline::new(config.limits.max_run_s);
    let trial = MazeTrial {
        index: 0,
        start: run.start,
        goal: run.goal,
    };
    let opts = MazeRunOptions {
        obs_steps: config.obs_steps,
        seed: run.seed,
        keep_samples_every: 0,
    };
    for &method in &run.methods {
        let fail =
            |message: String| emit.send("error", json!({ "method": method, "message": message }));
        let params = MazeParams {
            max_steps: Some(run.max_steps),
            ..MazeParams::default()
        };
        let mut env = match MazeEnv::new(config.layout.clone(), params) {
            Ok(env) => env,
            Err(e) => {
                let _ = fail(e.to_string());
                return;
            }
        };
        for &c in &run.obstacles {
            if let Err(e) = env.add_obstacle(c) {
                let _ = fail(e.to_string());
                return;
            }
        }
        let mut ctrl = match (config.controllers)(method, &run.obstacles) {
            Ok(c) => c,
            Err(e) => {
                let _ = fail(e);
                return;
            }
        };
        let begin = json!({
            "method": method,
            "start": [run.start.0, run.start.1],
            "goal": [run.goal.0, run.goal.1],
            "obstacles": run.obstacles.iter().map(|c| [c.0, c.1]).collect::<Vec<_>>(),
            "max_steps": run.max_steps,
        });
        if emit.send("begin", begin).is_err() {
            return;
        }
        let mut observe = |e: MazeEvent| {
            let sent = match e {
                MazeEvent::Call {
                    index,
                    wall_s,
                    planned,
                    pos,
                    elites,
                } => {
                    let mut v = json!({ "method": method, "index": index, "wall_s": wall_s,
                                        "planned": planned, "pos": cells(pos) });
                    if run.elites && planned {
                        let shown: Vec<Vec<Value>> = elites
                            .iter()
                            .take(ELITES_SENT)
                            .map(|path| path.iter().map(|&p| cells(p)).collect())
                            .collect();
                        v["elites"] = json!(shown);
                    }
                    emit.send("call", v)
                }
                MazeEvent::Step { index, pos } => emit.send(
                    "step",
                    json!({ "method": method, "index": index, "pos": cells(pos) }),
                ),
            };
            deadline.check(sent)
        };
        let t0 = std::time::Instant::now();
        let outcome = run_maze_trial_observed(&mut env, &trial, ctrl.as_mut(), &opts, &mut observe)
            .map(|done| {
                done.map(|(record, _)| {
                    json!({
                        "method": method, "success": record.success, "reason": record.reason,
                        "steps": record.steps, "replans": record.replans,
                        "planner_calls": record.planner_calls,
                        "wall_s": t0.elapsed().as_secs_f64(),
                    })
                })
            });
        if !deadline.send_end(emit, method, outcome) {
            return;
        }
    }
}
