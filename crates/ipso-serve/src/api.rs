//! Request bodies and the maze run's validation: every field is checked against the maze and
//! the limits before anything runs; what fails gets a 4xx with a message naming the field.

use crate::config::{Limits, METHODS};
use crate::error::ApiError;
use ipso_envs::maze::{Cell, MazeLayout};
use serde::Deserialize;
use serde::de::DeserializeOwned;

/// The body of `POST /api/maze/run`, as sent (unchecked).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MazeRequest {
    /// The page's id (1–64 of `A-Z a-z 0-9 _ -`); one run at a time per id.
    pub client: String,
    /// Start cell `[row, col]`.
    pub start: [i64; 2],
    /// Goal cell `[row, col]`.
    pub goal: [i64; 2],
    /// New obstacle cells `[[row, col], …]`.
    #[serde(default)]
    pub obstacles: Vec<[i64; 2]>,
    /// Methods to run one after another, from the same start (names from [`METHODS`]).
    pub methods: Vec<String>,
    /// Step limit of each method's trial (default and most: the server's limit).
    #[serde(default)]
    pub max_steps: Option<u64>,
    /// Seed of the controllers' random draws (default 0).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Send CEM's elite sequences with each planned call (default false).
    #[serde(default)]
    pub elites: Option<bool>,
}

/// A checked maze run request.
#[derive(Debug, Clone, PartialEq)]
pub struct MazeRun {
    /// The client's id.
    pub client: String,
    /// Start cell.
    pub start: Cell,
    /// Goal cell.
    pub goal: Cell,
    /// Obstacle cells, distinct and free.
    pub obstacles: Vec<Cell>,
    /// Methods, distinct and known.
    pub methods: Vec<&'static str>,
    /// Step limit of each trial.
    pub max_steps: usize,
    /// Controllers' seed.
    pub seed: u64,
    /// Send CEM's elites with planned calls.
    pub elites: bool,
}

/// Parse a request body: bad JSON is a 400, well-formed JSON of the wrong shape a 422.
pub fn parse<T: DeserializeOwned>(body: &[u8]) -> Result<T, ApiError> {
    serde_json::from_slice(body).map_err(|e| {
        use serde_json::error::Category;
        match e.classify() {
            Category::Data => ApiError::invalid(format!("wrong request fields: {e}")),
            _ => ApiError::bad(format!("the body is not valid JSON: {e}")),
        }
    })
}

/// A cell of the request checked to lie inside the maze and off its walls.
fn free_cell(layout: &MazeLayout, what: &str, c: [i64; 2]) -> Result<Cell, ApiError> {
    let (rows, cols) = (layout.rows() as i64, layout.cols() as i64);
    if !(0..rows).contains(&c[0]) || !(0..cols).contains(&c[1]) {
        return Err(ApiError::invalid(format!(
            "{what} [{}, {}] is outside the maze ({rows} rows x {cols} columns)",
            c[0], c[1]
        )));
    }
    let cell = (c[0] as usize, c[1] as usize);
    if !layout.is_free(cell) {
        return Err(ApiError::invalid(format!(
            "{what} [{}, {}] is a wall cell",
            c[0], c[1]
        )));
    }
    Ok(cell)
}

/// A client id checked: 1–64 of `A-Z a-z 0-9 _ -`.
pub fn check_client(client: &str) -> Result<(), ApiError> {
    let id_ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    if client.is_empty() || client.len() > 64 || !client.chars().all(id_ok) {
        return Err(ApiError::invalid(
            "client: 1 to 64 characters of A-Z a-z 0-9 _ -",
        ));
    }
    Ok(())
}

/// Methods checked: 1 or more, each known (`known`) and listed once.
pub fn check_methods(
    asked: &[String],
    known: &[&'static str],
) -> Result<Vec<&'static str>, ApiError> {
    if asked.is_empty() || asked.len() > known.len() {
        return Err(ApiError::invalid(format!(
            "methods: 1 to {} of {}",
            known.len(),
            known.join(", ")
        )));
    }
    let mut methods = Vec::with_capacity(asked.len());
    for m in asked {
        let Some(&name) = known.iter().find(|k| **k == m.as_str()) else {
            let shown: String = m.chars().take(40).collect();
            return Err(ApiError::invalid(format!(
                "unknown method `{shown}` (available: {})",
                known.join(", ")
            )));
        };
        if methods.contains(&name) {
            return Err(ApiError::invalid(format!(
                "method `{name}` is listed twice"
            )));
        }
        methods.push(name);
    }
    Ok(methods)
}

/// A step limit checked against `most` (default: `most`).
pub fn check_steps(asked: Option<u64>, most: usize) -> Result<usize, ApiError> {
    match asked {
        None => Ok(most),
        Some(n) if (1..=most as u64).contains(&n) => Ok(n as usize),
        Some(n) => Err(ApiError::invalid(format!(
            "max_steps {n}: must be 1 to {most}"
        ))),
    }
}

/// Check a maze request against the maze and the limits.
pub fn validate_maze(
    req: MazeRequest,
    layout: &MazeLayout,
    limits: &Limits,
) -> Result<MazeRun, ApiError> {
    check_client(&req.client)?;
    let start = free_cell(layout, "start", req.start)?;
    let goal = free_cell(layout, "goal", req.goal)?;
    if start == goal {
        return Err(ApiError::invalid("start and goal are the same cell"));
    }
    if req.obstacles.len() > limits.max_obstacles {
        return Err(ApiError::invalid(format!(
            "obstacles: {} cells, at most {}",
            req.obstacles.len(),
            limits.max_obstacles
        )));
    }
    let mut obstacles = Vec::with_capacity(req.obstacles.len());
    for &c in &req.obstacles {
        let cell = free_cell(layout, "obstacle", c)?;
        if cell == start || cell == goal {
            return Err(ApiError::invalid(format!(
                "obstacle [{}, {}] is on the start or the goal",
                c[0], c[1]
            )));
        }
        if obstacles.contains(&cell) {
            return Err(ApiError::invalid(format!(
                "obstacle [{}, {}] is listed twice",
                c[0], c[1]
            )));
        }
        obstacles.push(cell);
    }
    let methods = check_methods(&req.methods, &METHODS)?;
    let max_steps = check_steps(req.max_steps, limits.max_steps)?;
    Ok(MazeRun {
        client: req.client,
        start,
        goal,
        obstacles,
        methods,
        max_steps,
        seed: req.seed.unwrap_or(0),
        elites: req.elites.unwrap_or(false),
    })
}
