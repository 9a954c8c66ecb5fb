//! `ipso collect`: generate demonstration datasets (the maze expert) into Zarr stores.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use ipso_data::maze_demos::{
    MazeDemoInfo, MazeDemoParams, demo_figure, demos_to_episodes, generate_maze_demos,
    save_maze_demos, write_demo_info,
};
use ipso_envs::maze::MazeLayout;

/// Which dataset to collect.
#[derive(Subcommand)]
pub enum CollectCommand {
    /// Maze expert demonstrations: smooth, wall-free paths between random free cells.
    Maze(CollectMazeArgs),
}

/// Arguments of `ipso collect maze`.
#[derive(Args)]
pub struct CollectMazeArgs {
    /// Layout: large, medium, umaze, or a file in the `#` / `O` notation.
    #[arg(long, default_value = "large")]
    pub layout: String,
    /// Number of demonstrations.
    #[arg(long, default_value_t = 1000, value_parser = super::at_least_one)]
    pub episodes: usize,
    /// Seed of the generator (episode i depends only on seed and i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output Zarr store (a folder).
    #[arg(long, default_value = "data/maze_large.zarr")]
    pub out: PathBuf,
    /// Also draw the first demonstrations into this PNG.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// How many demonstrations the PNG shows.
    #[arg(long, default_value_t = 8, value_parser = super::at_least_one)]
    pub render_count: usize,
    /// Largest offset of a start from its cell centre, per axis (cells; default 0.2).
    #[arg(long, allow_negative_numbers = true)]
    pub start_jitter: Option<f64>,
    /// Largest offset of a goal from its cell centre, per axis (cells; default 0: centres).
    #[arg(long, allow_negative_numbers = true)]
    pub goal_jitter: Option<f64>,
    /// Wall clearance required within one cell of the start (cells; default 0: off, the
    /// wall margin of 0.25 everywhere); lets `--start-jitter` reach up to 0.5 minus it.
    #[arg(long, allow_negative_numbers = true)]
    pub start_clearance: Option<f64>,
    /// Replace an existing store at `--out` (without it, an existing store is refused).
    #[arg(long)]
    pub force: bool,
}

/// Run `ipso collect`.
pub fn run(c: CollectCommand) -> Result<()> {
    match c {
        CollectCommand::Maze(a) => maze(a),
    }
}

fn maze(a: CollectMazeArgs) -> Result<()> {
    let layout = MazeLayout::named_or_file(&a.layout)?;
    if a.out.exists() && !(a.out.is_dir() && is_empty_dir(&a.out)) {
        if !(a.out.is_dir() && a.out.join(".zgroup").is_file()) {
            bail!(
                "--out {} exists and is not a Zarr store; choose another --out",
                a.out.display()
            );
        }
        if !a.force {
            bail!(
                "--out {} already holds a Zarr store; pass --force to replace it, or choose another --out",
                a.out.display()
            );
        }
    }
    if let Some(png) = &a.render
        && png.exists()
        && !a.force
    {
        bail!(
            "--render {} exists; pass --force to replace it, or choose another file",
            png.display()
        );
    }
    let d = MazeDemoParams::default();
    let params = MazeDemoParams {
        start_jitter: a.start_jitter.unwrap_or(d.start_jitter),
        goal_jitter: a.goal_jitter.unwrap_or(d.goal_jitter),
        start_clearance: a.start_clearance.unwrap_or(d.start_clearance),
        ..d
    };
    params.validate()?;
    let t0 = Instant::now();
    let n = a.episodes;
    let every = (n / 100).max(1);
    let demos = generate_maze_demos(&layout, &params, n, a.seed, |k| {
        if k % every == 0 || k == n {
            eprint!("\rcollecting maze demonstrations: {k}/{n}");
            let _ = std::io::stderr().flush();
        }
    })?;
    eprintln!();
    let eps = demos_to_episodes(&demos)?;
    // Built beside --out and moved into place whole: a failure leaves no partial store.
    let staged = ipso_envs::atomic::StagedDir::new(&a.out)?;
    save_maze_demos(staged.path(), &eps).with_context(|| format!("writing {}", a.out.display()))?;
    let info = MazeDemoInfo {
        layout_name: a.layout.clone(),
        layout: layout.to_text(),
        seed: a.seed,
        episodes: n,
        steps: eps.len(),
        params,
    };
    write_demo_info(staged.path(), &info)
        .with_context(|| format!("writing {}", a.out.display()))?;
    staged.commit()?;
    let lens: Vec<usize> = demos.iter().map(|d| d.len()).collect();
    let (min, max) = (
        lens.iter().min().copied().unwrap_or(0),
        lens.iter().max().copied().unwrap_or(0),
    );
    let routes = demos
        .iter()
        .filter(|d| d.route.len() > 1)
        .map(|d| d.route.len() - 1)
        .sum::<usize>();
    println!(
        "maze {}: {n} episodes, {} steps, mean length {:.1} steps (min {min}, max {max}), mean route {:.1} cells, {:.2} s",
        a.layout,
        eps.len(),
        eps.len() as f64 / n as f64,
        routes as f64 / n as f64,
        t0.elapsed().as_secs_f64()
    );
    println!("wrote {}", a.out.display());
    if let Some(png) = &a.render {
        let k = a.render_count.min(n);
        demo_figure(&layout, &demos[..k]).save_png(png)?;
        println!("wrote {} ({k} demonstrations)", png.display());
    }
    Ok(())
}

fn is_empty_dir(p: &std::path::Path) -> bool {
    std::fs::read_dir(p).is_ok_and(|mut d| d.next().is_none())
}
