//! Runs, whichever the task: the client registry (one open run per client, a bound over all),
//! the CPU-bound worker a run is computed on, and the SSE stream of its events. A run ends
//! early when its stream is dropped (the client went away), when it passes its wall-time
//! limit, or on an error; its slot is freed whichever way it ends.

use crate::config::ServeConfig;
use crate::error::ApiError;
use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, KeepAliveStream, Sse};
use futures_util::stream::{self, Stream};
use serde_json::{Value, json};
use std::collections::HashSet;
use std::convert::Infallible;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{Semaphore, mpsc};

/// Shared server state.
pub struct AppState {
    /// What the server was started with.
    pub config: ServeConfig,
    active: Mutex<HashSet<String>>,
    computing: Arc<Semaphore>,
}

impl AppState {
    /// Fresh state over `config`.
    pub fn new(config: ServeConfig) -> Self {
        let computing = Arc::new(Semaphore::new(config.limits.max_computing.max(1)));
        Self {
            config,
            active: Mutex::new(HashSet::new()),
            computing,
        }
    }

    fn clients(&self) -> std::sync::MutexGuard<'_, HashSet<String>> {
        self.active.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A client's open run; dropping it frees the client and the slot.
struct Slot {
    state: Arc<AppState>,
    client: String,
}

impl Slot {
    fn take(state: &Arc<AppState>, client: &str) -> Result<Self, ApiError> {
        let mut active = state.clients();
        if active.contains(client) {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                "this client has a run open already (one at a time)",
            ));
        }
        if active.len() >= state.config.limits.max_runs {
            return Err(ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                "the server has as many runs open as it takes; try again shortly",
            ));
        }
        active.insert(client.to_string());
        Ok(Self {
            state: state.clone(),
            client: client.to_string(),
        })
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.state.clients().remove(&self.client);
    }
}

/// A run's event stream.
pub type EventStream = Pin<Box<dyn Stream<Item = Result<Event, Infallible>> + Send>>;

/// A run's response: its events with a keep-alive comment every half second.
pub type RunResponse = Sse<KeepAliveStream<EventStream>>;

/// The client has gone away: its stream is closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gone;

/// Where a run sends its events.
pub struct Emit {
    tx: mpsc::UnboundedSender<Event>,
}

impl Emit {
    /// Send event `name` with JSON data `v`; `Err(Gone)` once the client has gone.
    pub fn send(&self, name: &str, v: Value) -> Result<(), Gone> {
        let event = Event::default().event(name).data(v.to_string());
        self.tx.send(event).map_err(|_| Gone)
    }
}

/// `GET /api/status`: how many runs are open.
pub async fn status(State(st): State<Arc<AppState>>) -> Json<Value> {
    Json(json!({ "active_runs": st.clients().len() }))
}

/// A request body, or a 4xx saying why it could not be read (too large, most often).
pub fn read_body(st: &AppState, body: Result<Bytes, BytesRejection>) -> Result<Bytes, ApiError> {
    body.map_err(|e| {
        let status = e.status();
        let status = if status.is_client_error() {
            status
        } else {
            StatusCode::BAD_REQUEST
        };
        ApiError::new(
            status,
            format!(
                "cannot read the body (at most {} bytes): {e}",
                st.config.limits.max_body_bytes
            ),
        )
    })
}

/// Take `client`'s slot and compute `job` on a worker (at most `max_computing` at once),
/// streaming what it emits; `done` is the last event, after the slot is freed.
pub fn open_run(
    st: &Arc<AppState>,
    client: &str,
    job: impl FnOnce(&ServeConfig, &Emit) + Send + 'static,
) -> Result<RunResponse, ApiError> {
    let slot = Slot::take(st, client)?;
    let (tx, rx) = mpsc::unbounded_channel::<Event>();
    let state = st.clone();
    tokio::spawn(async move {
        // Wait for a worker; a client that goes away while it waits frees its slot at once.
        let permit = tokio::select! {
            p = state.computing.clone().acquire_owned() => p,
            () = tx.closed() => return,
        };
        let Ok(permit) = permit else {
            return;
        };
        let worker = tokio::task::spawn_blocking(move || {
            let emit = Emit { tx };
            let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                job(&state.config, &emit)
            }));
            if done.is_err() {
                let message = "the run failed inside the server";
                let _ = emit.send("error", json!({ "message": message }));
            }
            // Free the slot before the stream ends, so a client that saw the end may run again.
            drop((slot, permit));
            let _ = emit.send("done", json!({}));
        });
        let _ = worker.await;
    });
    let events: EventStream = Box::pin(stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|e| (Ok(e), rx))
    }));
    Ok(Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_millis(500))))
}

/// Turns a trial's observer verdict into control flow: stop when the client has gone or the
/// run is past `limit_s` (then `*timed_out` is set).
pub struct Deadline {
    started: std::time::Instant,
    limit_s: f64,
    /// Set once the run passed its limit.
    pub timed_out: bool,
}

impl Deadline {
    /// A deadline `limit_s` seconds from now.
    pub fn new(limit_s: f64) -> Self {
        Self {
            started: std::time::Instant::now(),
            limit_s,
            timed_out: false,
        }
    }

    /// Continue when `sent` went through and time is left.
    pub fn check(&mut self, sent: Result<(), Gone>) -> std::ops::ControlFlow<()> {
        if self.started.elapsed().as_secs_f64() > self.limit_s {
            self.timed_out = true;
            return std::ops::ControlFlow::Break(());
        }
        match sent {
            Ok(()) => std::ops::ControlFlow::Continue(()),
            Err(Gone) => std::ops::ControlFlow::Break(()),
        }
    }

    /// The error message of a run past its limit.
    pub fn message(&self) -> String {
        format!("the run passed its time limit ({} s)", self.limit_s)
    }

    /// Send how `method`'s trial ended: its `end` event (the trial finished), the time-limit
    /// error (the observer stopped it past the limit) or the trial's own error. True when the
    /// run goes on with its next method; false when the client has gone or the trial did not
    /// finish.
    pub fn send_end<E: std::fmt::Display>(
        &self,
        emit: &Emit,
        method: &str,
        outcome: Result<Option<Value>, E>,
    ) -> bool {
        let fail = |message: String| {
            let _ = emit.send("error", json!({ "method": method, "message": message }));
            false
        };
        match outcome {
            Ok(Some(end)) => emit.send("end", end).is_ok(),
            Ok(None) if self.timed_out => fail(self.message()),
            Ok(None) => false,
            Err(e) => fail(e.to_string()),
        }
    }
}
