//! `ipso replay pusht`: replay every recorded demonstration's actions from its first state and
//! report how far the simulated block drifts from the recorded one (printed and as JSON).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use ipso_data::pusht::{PushTDataset, store_path};
use ipso_envs::pusht::replay::{ReplayStats, replay, summarize};
use ipso_envs::pusht::{PushT, PushTParams};

/// Which task to replay.
#[derive(Subcommand)]
pub enum ReplayCommand {
    /// Replay the PushT human demonstrations in the rapier port.
    Pusht(ReplayPushtArgs),
    /// Replay the reference fixture's scripted pushes and compare its 96 x 96 renders.
    PushtFixture(ReplayFixtureArgs),
}

/// Options of `ipso replay pusht-fixture`.
#[derive(Args)]
pub struct ReplayFixtureArgs {
    /// The reference fixture (its PNGs are read from the same folder).
    #[arg(
        long,
        default_value = "crates/ipso-envs/tests/fixtures/pusht_reference.json"
    )]
    pub fixture: PathBuf,
    /// Where to write the per-case report (JSON).
    #[arg(long, default_value = "runs/replay_pusht_fixture.json")]
    pub out: PathBuf,
}

/// Options of `ipso replay pusht`.
#[derive(Args)]
pub struct ReplayPushtArgs {
    /// Path to pusht_cchi_v7_replay.zarr (default: $IPSO_DATA_DIR/pusht/pusht_cchi_v7_replay.zarr).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Replay only the first N episodes.
    #[arg(long, value_parser = super::at_least_one)]
    pub limit: Option<usize>,
    /// Where to write the per-episode results and the summary (JSON).
    #[arg(long, default_value = "runs/replay_pusht.json")]
    pub out: PathBuf,
    /// Also write an animated GIF of this episode (simulated state, 512 px frames halved).
    #[arg(long)]
    pub gif_episode: Option<usize>,
    /// Where to write the GIF.
    #[arg(long, default_value = "runs/replay_pusht.gif")]
    pub gif_out: PathBuf,
    /// Print one line per episode.
    #[arg(long)]
    pub verbose: bool,
}

/// Run a replay subcommand.
pub fn run(cmd: ReplayCommand) -> Result<()> {
    match cmd {
        ReplayCommand::Pusht(a) => run_pusht(a),
        ReplayCommand::PushtFixture(a) => run_fixture(a),
    }
}

/// Replay the PushT demonstrations.
fn run_pusht(a: ReplayPushtArgs) -> Result<()> {
    let store = store_path(a.data.as_deref())?;
    let ds = PushTDataset::load(&store, false)
        .with_context(|| format!("loading the PushT dataset from {}", store.display()))?;
    let n = a.limit.unwrap_or(usize::MAX).min(ds.num_episodes());
    if let Some(g) = a.gif_episode
        && g >= ds.num_episodes()
    {
        bail!(
            "--gif-episode {g}: the dataset has {} episodes",
            ds.num_episodes()
        );
    }
    let mut env = PushT::new(PushTParams::default());
    let t0 = std::time::Instant::now();
    let mut stats: Vec<ReplayStats> = Vec::with_capacity(n);
    for i in 0..n {
        let s = replay(
            &mut env,
            &ds.episode_states(i)?,
            &ds.episode_actions(i)?,
            |_| {},
        )?;
        if a.verbose {
            println!(
                "episode {i:3}: {:3} steps  block err max {:7.3} px mean {:6.3} px  angle max {:.4} mean {:.4} rad  coverage sim {:.3} rec {:.3}",
                s.steps,
                s.max_pos_err,
                s.mean_pos_err,
                s.max_angle_err,
                s.mean_angle_err,
                s.final_coverage_sim,
                s.final_coverage_rec
            );
        }
        stats.push(s);
    }
    let secs = t0.elapsed().as_secs_f64();
    let (median, p90, cov_ok) = summarize(&stats, 0.05);
    let steps: usize = stats.iter().map(|s| s.steps).sum();
    println!(
        "replayed {n} episodes ({steps} steps) in {secs:.2} s: per-episode max block error median {median:.3} px, p90 {p90:.3} px; final coverage within 0.05 of recorded in {:.1}% of episodes",
        cov_ok * 100.0
    );
    if let Some(dir) = a.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = serde_json::json!({
        "store": store,
        "episodes": n,
        "steps": steps,
        "seconds": secs,
        "median_max_pos_err_px": median,
        "p90_max_pos_err_px": p90,
        "final_coverage_within_0.05": cov_ok,
        "per_episode": stats,
    });
    ipso_envs::atomic::write(&a.out, serde_json::to_string_pretty(&json)?)?;
    println!("wrote {}", a.out.display());
    if let Some(g) = a.gif_episode {
        write_gif(&mut env, &ds, g, &a.gif_out)?;
        println!("wrote {}", a.gif_out.display());
    }
    Ok(())
}

/// Replay episode `ep` again, recording a frame per step, and save them as a GIF.
fn write_gif(env: &mut PushT, ds: &PushTDataset, ep: usize, path: &std::path::Path) -> Result<()> {
    let mut scenes = Vec::new();
    replay(
        env,
        &ds.episode_states(ep)?,
        &ds.episode_actions(ep)?,
        |e| {
            scenes.push(ipso_eval::pusht::SceneState {
                agent: e.agent().0,
                block: e.block_pose(),
                action: None,
            })
        },
    )?;
    let (params, goal) = (env.params().clone(), env.goal());
    ipso_eval::pusht::write_gif(&params, goal, &[], &scenes, path)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Numbers of a JSON array.
fn nums(v: &serde_json::Value) -> Result<Vec<f64>> {
    v.as_array()
        .context("expected an array")?
        .iter()
        .map(|x| x.as_f64().context("expected a number"))
        .collect()
}

/// Scripted pushes: per-case max block error over the fixture's steps; renders: MAE of our
/// 96 x 96 image of each case's final recorded state against the reference PNG.
fn run_fixture(a: ReplayFixtureArgs) -> Result<()> {
    use ipso_envs::pusht::Pose;
    use ipso_envs::pusht::render::{Scene, render_image};
    use ipso_envs::pusht::replay::angle_error;
    let text = std::fs::read_to_string(&a.fixture)
        .with_context(|| format!("reading {}", a.fixture.display()))?;
    let r: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", a.fixture.display()))?;
    let dir = a.fixture.parent().map(PathBuf::from).unwrap_or_default();
    let params = PushTParams::default();
    let goal = params.goal();
    let mut env = PushT::new(params.clone());
    let cases = r["cases"].as_array().context("fixture has no cases")?;
    let mut rows = Vec::new();
    let mut within = 0;
    for case in cases {
        let seed = case["seed"].as_u64().context("case without seed")?;
        env.try_reset(seed)?;
        let (mut max_pos, mut max_ang) = (0.0f64, 0.0f64);
        let states = case["states"].as_array().context("case without states")?;
        let actions = case["actions"].as_array().context("case without actions")?;
        for (act, st) in actions.iter().zip(states) {
            let (act, want) = (nums(act)?, nums(st)?);
            if act.len() != 2 || want.len() < 5 {
                bail!(
                    "case of seed {seed}: an action needs 2 numbers and a state 5 (agent x, y, block x, y, angle), got {} and {}",
                    act.len(),
                    want.len()
                );
            }
            let s = env.try_step([act[0], act[1]])?.obs.state;
            max_pos = max_pos.max(((s[2] - want[2]).powi(2) + (s[3] - want[3]).powi(2)).sqrt());
            max_ang = max_ang.max(angle_error(s[4], want[4]));
        }
        within += usize::from(max_pos <= 2.0);
        let last = nums(states.last().context("empty states")?)?;
        if last.len() < 5 {
            bail!(
                "case of seed {seed}: a state needs 5 numbers, got {}",
                last.len()
            );
        }
        let scene = Scene {
            params: &params,
            agent: [last[0], last[1]],
            block: Pose::new(last[2], last[3], last[4]),
            goal,
            obstacles: &[],
            action: None,
        };
        let ours = render_image(&scene, params.image_size);
        let png_path = dir.join(case["image_96"].as_str().context("case without image")?);
        let png = image::open(&png_path)
            .with_context(|| format!("reading {}", png_path.display()))?
            .to_rgb8()
            .into_raw();
        if png.len() != ours.len() {
            bail!(
                "{} is not a {1}x{1} RGB picture",
                png_path.display(),
                params.image_size
            );
        }
        let mae = ours
            .iter()
            .zip(&png)
            .map(|(x, y)| (*x as f64 - *y as f64).abs())
            .sum::<f64>()
            / ours.len() as f64;
        println!(
            "seed {seed:>6}: {} steps, max block error {max_pos:8.3} px, {max_ang:.4} rad; render MAE {mae:.3}",
            actions.len()
        );
        rows.push(serde_json::json!({"seed": seed, "steps": actions.len(),
            "max_pos_err_px": max_pos, "max_angle_err_rad": max_ang, "render_mae": mae}));
    }
    println!(
        "{within} of {} scripted cases stay within 2 px",
        cases.len()
    );
    if let Some(d) = a.out.parent() {
        std::fs::create_dir_all(d)?;
    }
    let json = serde_json::json!({"cases": rows, "within_2px": within, "total": cases.len()});
    ipso_envs::atomic::write(&a.out, serde_json::to_string_pretty(&json)?)?;
    println!("wrote {}", a.out.display());
    Ok(())
}
