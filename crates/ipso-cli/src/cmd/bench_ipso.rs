//! `ipso bench ipso`: the time of an IPSO replan on fixed recorded planning states
//! (`bench/states/TASK.json`), median and p90 of the whole call and of each phase (policy
//! draws, C_π forwards, dynamics rollouts, G, and the rest: CEM's sampling, sorting and
//! refitting, proposals, copies), and of the policy call (the same states without obstacles,
//! so IPSO only draws and checks); with `--torch-python`, the same replans in PyTorch
//! (`bench/torch_ipso.py`) in the same run, and the ratio. Nothing is asserted on time.
//! `--record N` makes a states file instead, from IPSO trials of a tuning seed.

use super::bench_ipso_states::{RecordedState, Recorder, STATES_FORMAT, StatesFile};
use super::bench_torch::{TORCH_PYTHON_ENV, omp_wait_policy, resolve_python};
use super::eval_maze::controller as maze_controller;
use super::methods::{MethodArgs, MethodSettings, Task};
use super::planning_model::PlanningModel;
use super::pusht_methods::pusht_controller;
use super::run_dir::load_eval_policy;
use anyhow::{Context as _, Result, bail};
use clap::Args;
use ipso_envs::maze::{Cell, MazeEnv, MazeLayout, MazeParams};
use ipso_envs::pusht::{Obstacle, ObstacleSampler, PushT, PushTParams};
use ipso_eval::maze::median;
use ipso_eval::maze::{MazeRunOptions, Placement, placed_trials, run_maze_trial};
use ipso_eval::pusht::{
    EnvSeeds, PolicyInput, PushTRunOptions, make_pusht_trials, run_pusht_trial,
};
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::{Context, Controller};
use ipso_steer::phases::{PhaseTimes, measure};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// Arguments of `ipso bench ipso`.
#[derive(Args)]
pub struct BenchIpsoArgs {
    /// Task: `maze` or `pusht`.
    #[arg(long, default_value = "pusht")]
    pub task: String,
    /// States file (default bench/states/TASK.json); with --record, the file written.
    #[arg(long)]
    pub states: Option<PathBuf>,
    /// Policy directory (default models/TASK).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// PushT planning model: `full`, `weak`, `oracle` or a model directory.
    #[arg(long, default_value = "full")]
    pub dynamics: String,
    /// Timed calls per state (after one untimed warm-up call).
    #[arg(long, default_value_t = 3, value_parser = super::at_least_one)]
    pub repeats: usize,
    /// Time only the first N states of the file.
    #[arg(long, value_parser = super::at_least_one)]
    pub limit: Option<usize>,
    /// The method settings timed (defaults: the task's reference IPSO).
    #[command(flatten)]
    pub settings: MethodArgs,
    /// JSON output file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Python with torch for the PyTorch replan (default: $IPSO_TORCH_PYTHON; else skipped).
    #[arg(long)]
    pub torch_python: Option<PathBuf>,
    /// The PyTorch replan script.
    #[arg(long, default_value = "bench/torch_ipso.py")]
    pub torch_script: PathBuf,
    /// Record a states file instead of timing: N planned calls of IPSO trials of `--seed` (a
    /// tuning seed; the first 2 planned calls of each trial in turn), written to --states.
    #[arg(long, value_parser = super::at_least_one)]
    pub record: Option<usize>,
    /// Run seed of the recorded trials.
    #[arg(long, default_value_t = 5)]
    pub seed: u64,
    /// Trials the recording may run at most.
    #[arg(long, default_value_t = 60, value_parser = super::at_least_one)]
    pub max_trials: usize,
}

/// What every replan of the bench needs.
struct Setup {
    task: Task,
    policy: Arc<DiffusionPolicy>,
    settings: MethodSettings,
    model: Option<PlanningModel>,
    layout: MazeLayout,
}

impl Setup {
    fn load(a: &BenchIpsoArgs) -> Result<Self> {
        let task = match a.task.as_str() {
            "maze" => Task::Maze,
            "pusht" => Task::PushT,
            other => bail!("--task `{other}` is not known (use `maze` or `pusht`)"),
        };
        let dir = a
            .policy
            .clone()
            .unwrap_or_else(|| PathBuf::from("models").join(&a.task));
        let obs_dim = if task == Task::Maze { 4 } else { 20 };
        let policy = load_eval_policy(&dir, false, obs_dim, &a.task)?;
        let settings = a.settings.resolve(task)?;
        let model = match task {
            Task::PushT => Some(PlanningModel::load(&a.dynamics)?.0),
            Task::Maze => None,
        };
        Ok(Self {
            task,
            policy,
            settings,
            model,
            layout: MazeLayout::large(),
        })
    }

    /// IPSO for a state's obstacles (`obstacles` as a states file stores them).
    fn ipso(&self, obstacles: &Value) -> Result<Box<dyn Controller>> {
        match (self.task, &self.model) {
            (Task::PushT, Some(m)) => {
                let obs: Vec<Obstacle> = serde_json::from_value(obstacles.clone())
                    .context("a PushT state's obstacles are not discs {center, radius}")?;
                pusht_controller("ipso", &self.policy, (m, &[]), &obs, &self.settings)
            }
            _ => {
                let cells: Vec<Cell> = serde_json::from_value(obstacles.clone())
                    .context("a maze state's obstacles are not cells [row, col]")?;
                maze_controller("ipso", &self.policy, &self.layout, &cells, &self.settings)
            }
        }
    }
}

/// Run the benchmark (or the recording).
pub fn run(a: BenchIpsoArgs) -> Result<()> {
    let setup = Setup::load(&a)?;
    let states_path = a
        .states
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("bench/states/{}.json", a.task)));
    if let Some(n) = a.record {
        return record(&a, &setup, n, &states_path);
    }
    let file = StatesFile::read(&states_path, &a.task)?;
    let states = &file.states[..a.limit.unwrap_or(usize::MAX).min(file.states.len())];
    let threads = rayon::current_num_threads();
    eprintln!(
        "timing {} {} replans x {} repeats on {threads} threads ({})",
        states.len(),
        a.task,
        a.repeats,
        states_path.display()
    );
    let mut planned = Samples::default();
    let mut policy_calls = Vec::new();
    let mut not_planned = 0usize;
    let none = json!([]);
    for (i, s) in states.iter().enumerate() {
        for rep in 0..=a.repeats {
            let mut ctrl = setup.ipso(&s.obstacles)?;
            let (d, total, phases) = call(ctrl.as_mut(), s, (i * 1000 + rep) as u64)?;
            if rep == 0 {
                continue;
            }
            if d {
                planned.push(total, phases);
            } else {
                not_planned += 1;
            }
            let mut free = setup.ipso(&none)?;
            let (_, t, _) = call(free.as_mut(), s, (i * 1000 + rep) as u64)?;
            policy_calls.push(ms(t));
        }
    }
    let ours = planned.summary(&policy_calls, not_planned);
    print_summary("ours", &ours);
    let mut report = json!({
        "task": a.task,
        "states": states_path.display().to_string(),
        "states_timed": states.len(),
        "repeats": a.repeats,
        "threads": threads,
        "settings": setup.settings,
        "ours": ours,
    });
    match resolve_python(a.torch_python.clone()) {
        None => eprintln!(
            "PyTorch replan skipped (give --torch-python or set {TORCH_PYTHON_ENV} to a Python \
             with torch)"
        ),
        Some(py) => match super::bench_ipso_torch::run_torch_ipso(
            &py,
            &a.torch_script,
            &a,
            &setup.settings,
            &states_path,
            threads,
        ) {
            Ok(t) => {
                print_summary("torch", &t);
                let ratio =
                    |k: &str| Some(t[k]["median_ms"].as_f64()? / ours[k]["median_ms"].as_f64()?);
                let (planned, policy) = (ratio("planned_call"), ratio("policy_call"));
                if let Some(r) = planned {
                    println!("PyTorch / ours, median planned call: {r:.2}x");
                }
                report["torch"] = t;
                report["torch_over_ours_planned_call"] = json!(planned);
                report["torch_over_ours_policy_call"] = json!(policy);
                report["omp_wait_policy"] = json!(omp_wait_policy());
            }
            Err(e) => eprintln!("PyTorch replan not measured: {e}"),
        },
    }
    if let Some(out) = &a.out {
        ipso_envs::atomic::write(out, serde_json::to_string_pretty(&report)?)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// One timed `decide` on state `s` with a generator from `seed`: (planned, wall, phases).
fn call(
    ctrl: &mut dyn Controller,
    s: &RecordedState,
    seed: u64,
) -> Result<(bool, Duration, PhaseTimes)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (d, total, phases) = measure(|| {
        ctrl.decide(Context {
            obs_history: &s.obs_history,
            frames: None,
            plan_state: &s.plan_state,
            rng: &mut rng,
        })
    });
    Ok((d?.planned, total, phases))
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The `q`-quantile (nearest rank) of `v`.
fn quantile(mut v: Vec<f64>, q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    Some(v[i])
}

fn stat(v: &[f64]) -> Value {
    json!({"median_ms": median(v.to_vec()), "p90_ms": quantile(v.to_vec(), 0.9), "n": v.len()})
}

/// Per-call times of the planned calls, by phase.
#[derive(Default)]
struct Samples {
    total: Vec<f64>,
    draws: Vec<f64>,
    align: Vec<f64>,
    dynamics: Vec<f64>,
    g: Vec<f64>,
    rest: Vec<f64>,
}

impl Samples {
    fn push(&mut self, total: Duration, p: PhaseTimes) {
        self.total.push(ms(total));
        self.draws.push(ms(p.policy_draws));
        self.align.push(ms(p.alignment));
        self.dynamics.push(ms(p.dynamics));
        self.g.push(ms(p.g_only()));
        self.rest.push(ms(p.rest(total)));
    }

    fn summary(&self, policy_calls: &[f64], not_planned: usize) -> Value {
        json!({
            "planned_call": stat(&self.total),
            "phases": {
                "policy_draws": stat(&self.draws),
                "alignment": stat(&self.align),
                "dynamics": stat(&self.dynamics),
                "g": stat(&self.g),
                "rest": stat(&self.rest),
            },
            "policy_call": stat(policy_calls),
            "calls_that_did_not_plan": not_planned,
        })
    }
}

fn print_summary(who: &str, s: &Value) {
    let row = |name: &str, v: &Value| {
        let f = |k: &str| {
            v[k].as_f64()
                .map_or("-".to_string(), |x| format!("{x:9.1}"))
        };
        println!("  {name:<26} {} {}", f("median_ms"), f("p90_ms"));
    };
    println!("{who}: {:<26} {:>9} {:>9}", "", "median ms", "p90 ms");
    row("IPSO planned call", &s["planned_call"]);
    for (k, label) in [
        ("policy_draws", "  policy draws"),
        ("alignment", "  C_pi forwards"),
        ("dynamics", "  dynamics rollouts"),
        ("g", "  G"),
        ("rest", "  CEM bookkeeping, rest"),
    ] {
        row(label, &s["phases"][k]);
    }
    row("policy call (no obstacle)", &s["policy_call"]);
}

/// Planned calls a recording keeps per trial, so that the states spread over trials.
const PER_TRIAL: usize = 2;

/// Run IPSO trials of `--seed` and keep the first `n` planned calls as a states file.
fn record(a: &BenchIpsoArgs, setup: &Setup, n: usize, path: &PathBuf) -> Result<()> {
    let mut kept: Vec<RecordedState> = Vec::new();
    match setup.task {
        Task::PushT => {
            let trials = make_pusht_trials(
                a.max_trials,
                a.seed,
                EnvSeeds::Random,
                Some(&ObstacleSampler::default()),
            )?;
            for t in &trials {
                if kept.len() >= n {
                    break;
                }
                let obstacles = json!(t.obstacle.iter().collect::<Vec<_>>());
                let mut ipso = setup.ipso(&obstacles)?;
                let mut rec = Recorder {
                    inner: ipso.as_mut(),
                    trial: t.index,
                    obstacles,
                    calls: 0,
                    kept: Vec::new(),
                };
                let opts = PushTRunOptions {
                    obs_steps: setup.policy.meta.obs_steps,
                    input: PolicyInput::Keypoints,
                    seed: a.seed,
                    keep_scenes: false,
                };
                let mut env = PushT::new(PushTParams::default());
                run_pusht_trial(&mut env, t, &mut rec, &opts)?;
                eprintln!("trial {}: {} planned calls", t.index, rec.kept.len());
                kept.extend(rec.kept.into_iter().take(PER_TRIAL));
            }
        }
        Task::Maze => {
            let trials = placed_trials(
                &setup.layout,
                &setup.policy,
                a.max_trials,
                a.seed,
                Placement::named("horizon", &setup.policy).context("horizon placement")?,
            )?;
            let mut env = MazeEnv::new(setup.layout.clone(), MazeParams::default())?;
            for t in &trials {
                if kept.len() >= n {
                    break;
                }
                env.clear_obstacles();
                env.add_obstacle(t.cell)?;
                let obstacles = json!([t.cell]);
                let mut ipso = setup.ipso(&obstacles)?;
                let mut rec = Recorder {
                    inner: ipso.as_mut(),
                    trial: t.trial.index,
                    obstacles,
                    calls: 0,
                    kept: Vec::new(),
                };
                let opts = MazeRunOptions {
                    obs_steps: setup.policy.meta.obs_steps,
                    seed: a.seed,
                    keep_samples_every: 0,
                };
                run_maze_trial(&mut env, &t.trial, &mut rec, &opts)?;
                eprintln!("trial {}: {} planned calls", t.trial.index, rec.kept.len());
                kept.extend(rec.kept.into_iter().take(PER_TRIAL));
            }
        }
    }
    if kept.is_empty() {
        bail!("no IPSO call planned in {} trials", a.max_trials);
    }
    kept.truncate(n);
    let file = StatesFile {
        format: STATES_FORMAT,
        task: a.task.clone(),
        recorded_with: format!(
            "ipso bench ipso --task {} --record {n} --seed {} --max-trials {}",
            a.task, a.seed, a.max_trials
        ),
        states: kept,
    };
    ipso_envs::atomic::write(path, serde_json::to_string_pretty(&file)?)?;
    println!("wrote {} states to {}", file.states.len(), path.display());
    Ok(())
}
