//! Draw a Figure-1-style maze picture: an episode that follows a shortest route with an
//! obstacle on it, plus faint "sampled" sequences at a few replanning steps.
//! Usage: `cargo run -p ipso-envs --example maze_figure -- OUT.png`

use ipso_envs::Env;
use ipso_envs::maze::path::shortest_path;
use ipso_envs::maze::{MazeEnv, MazeLayout, MazeParams, positions_from_displacements};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "maze_figure.png".into());
    let layout = MazeLayout::large();
    let mut env = MazeEnv::new(layout.clone(), MazeParams::default())?;
    env.reset_to_cells((7, 1), (1, 10))?;
    let route = shortest_path(&layout, (7, 1), (1, 10)).ok_or("no route")?;
    env.add_obstacle(route[route.len() / 2])?;
    let mut samples = Vec::new();
    'walk: for (i, w) in route.windows(2).enumerate() {
        let d = [
            (w[1].0 as f64 - w[0].0 as f64) * 0.125,
            (w[1].1 as f64 - w[0].1 as f64) * 0.125,
        ];
        if i % 4 == 0 {
            // A fan of straight 16-step sequences around the current heading, as a policy might sample.
            for k in -2..=2 {
                let a = k as f64 * 0.15;
                let (c, s) = (a.cos(), a.sin());
                let step = [c * d[0] - s * d[1], s * d[0] + c * d[1]];
                samples.push(positions_from_displacements(env.obs().pos, &[step; 16]));
            }
        }
        for _ in 0..8 {
            let s = env.step(&d);
            if s.success || s.violation.is_some() {
                println!("ended: success {} violation {:?}", s.success, s.violation);
                break 'walk;
            }
        }
    }
    env.figure().samples(&samples).save_png(&out)?;
    println!("wrote {out}");
    Ok(())
}
