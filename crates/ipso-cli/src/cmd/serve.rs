//! `ipso serve`: start the local web page (crate `ipso-serve`) on the shipped weights, with the
//! controllers `ipso eval maze` and `ipso eval pusht` build at their default method settings;
//! the maze preset is the demo's Figure-1 scene.

use super::demo::{MAZE_DEMO_TRIAL, maze_demo_scene};
use super::eval_maze::controller;
use super::methods::MethodSettings;
use super::planning_model::PlanningModel;
use super::pusht_methods::pusht_controller;
use super::run_dir::load_eval_policy;
use anyhow::{Context, Result};
use clap::Args;
use ipso_envs::maze::MazeLayout;
use ipso_serve::{Limits, Preset, PushTSetup, ServeConfig};
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Arguments of `ipso serve`.
#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on (localhost unless told otherwise).
    #[arg(long, default_value_t = IpAddr::V4(Ipv4Addr::LOCALHOST))]
    pub bind: IpAddr,
    /// Port (0: any free one).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Maze policy directory.
    #[arg(long, default_value = "models/maze")]
    pub policy: PathBuf,
    /// PushT policy directory (the PushT view is left out when it or the dynamics model
    /// `models/pusht_dynamics/full` does not load).
    #[arg(long, default_value = "models/pusht")]
    pub pusht_policy: PathBuf,
}

/// The PushT view's setup: the policy, the `full` dynamics model, the default settings.
fn pusht_setup(dir: &Path) -> Result<PushTSetup> {
    let policy = load_eval_policy(dir, false, 20, "PushT")?;
    let (model, _) = PlanningModel::load("full")?;
    let settings = MethodSettings::pusht();
    let obs_steps = policy.meta.obs_steps;
    let controllers: ipso_serve::PushTControllerFactory = Arc::new(move |method, obstacles| {
        pusht_controller(method, &policy, (&model, &[]), obstacles, &settings)
            .map_err(|e| format!("{e:#}"))
    });
    Ok(PushTSetup {
        obs_steps,
        controllers,
    })
}

/// Start the server and serve until Ctrl-C.
pub fn run(a: ServeArgs) -> Result<()> {
    let layout = MazeLayout::large();
    let policy = load_eval_policy(&a.policy, false, 4, "maze")?;
    let (trial, cell) = maze_demo_scene(&layout, &policy, MAZE_DEMO_TRIAL)?;
    let preset = Preset {
        start: trial.start,
        goal: trial.goal,
        obstacles: vec![cell],
    };
    let pusht = match pusht_setup(&a.pusht_policy) {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!("ipso serve: the PushT view is off: {e:#}");
            None
        }
    };
    let obs_steps = policy.meta.obs_steps;
    let settings = MethodSettings::maze();
    let maze = layout.clone();
    let controllers: ipso_serve::ControllerFactory = Arc::new(move |method, obstacles| {
        controller(method, &policy, &maze, obstacles, &settings).map_err(|e| format!("{e:#}"))
    });
    let config = ServeConfig {
        layout,
        obs_steps,
        controllers,
        preset,
        pusht,
        limits: Limits::default(),
    };
    ipso_serve::serve_blocking(SocketAddr::new(a.bind, a.port), config, |addr| {
        println!("ipso serve: open http://{addr}/ (Ctrl-C stops)");
    })
    .with_context(|| format!("cannot serve on {}:{}", a.bind, a.port))
}
