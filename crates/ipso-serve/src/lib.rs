//! `ipso serve`: a local web page on which a person places new obstacles in the maze (or drags
//! an obstacle disc in PushT) and watches the methods run from the same start, step by step.
//!
//! This crate owns the HTTP side only: the routes and the page's files (`static/`, built into
//! the binary with `include_str!`), the JSON API's validation (`api`, `pusht`), the runs
//! streamed as server-sent events (`run`, `maze`, `pusht`) and the limits that keep a client
//! from holding the server (`config`). The maze, the controllers and the trial loop come from `ipso-envs`,
//! `ipso-steer` and `ipso-eval`; the caller (the CLI) hands in how controllers are built, so
//! the page runs exactly the methods `ipso eval maze` runs.

mod api;
mod config;
mod error;
mod maze;
mod page;
mod pusht;
mod run;

pub use api::{MazeRequest, MazeRun};
pub use config::{
    ControllerFactory, Limits, METHODS, PUSHT_METHODS, Preset, PushTControllerFactory, PushTSetup,
    ServeConfig,
};
pub use error::ApiError;
pub use pusht::{DiscRequest, PushTRequest, PushTRun};

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post};
use run::AppState;
use std::net::SocketAddr;
use std::sync::Arc;

/// The server's routes over `config`: the page, `GET /api/maze`, `GET /api/pusht`,
/// `GET /api/status`, and the runs `POST /api/maze/run` and `POST /api/pusht/run` (SSE streams).
pub fn router(config: ServeConfig) -> Router {
    let limit = config.limits.max_body_bytes;
    let state = Arc::new(AppState::new(config));
    Router::new()
        .route("/", get(page::index).fallback(error::method_not_allowed))
        .route("/app.js", get(page::script))
        .route("/sse.js", get(page::sse))
        .route("/pusht.js", get(page::pusht))
        .route("/style.css", get(page::style))
        .route(
            "/api/maze",
            get(maze::info).fallback(error::method_not_allowed),
        )
        .route(
            "/api/pusht",
            get(pusht::info).fallback(error::method_not_allowed),
        )
        .route(
            "/api/status",
            get(run::status).fallback(error::method_not_allowed),
        )
        .route(
            "/api/maze/run",
            post(maze::run).fallback(error::method_not_allowed),
        )
        .route(
            "/api/pusht/run",
            post(pusht::run).fallback(error::method_not_allowed),
        )
        .fallback(error::not_found)
        .layer(DefaultBodyLimit::max(limit))
        .with_state(state)
}

/// Serve `config` on an already bound listener until the process ends.
pub async fn serve(listener: tokio::net::TcpListener, config: ServeConfig) -> std::io::Result<()> {
    axum::serve(listener, router(config)).await
}

/// Bind `addr`, call `ready` with the bound address (port 0 picks a free one), then serve on
/// a runtime of its own until the process ends or Ctrl-C (which drops open runs at once).
pub fn serve_blocking(
    addr: SocketAddr,
    config: ServeConfig,
    ready: impl FnOnce(SocketAddr),
) -> std::io::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let served = runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr).await?;
        ready(listener.local_addr()?);
        tokio::select! {
            r = axum::serve(listener, router(config)) => r,
            _ = tokio::signal::ctrl_c() => Ok(()),
        }
    });
    // Runs still computing stop at their next event (their streams are gone); no waiting.
    runtime.shutdown_background();
    served
}
