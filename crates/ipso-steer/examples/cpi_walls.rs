//! Does C_π see the maze's walls? For random situations on the large maze (agent at a free cell,
//! random goal), score IPSO's radial proposals with C_π at several noise levels and report how
//! well each level separates wall-free proposals from those that enter a wall within the
//! executed steps (AUC: the chance that a wall-free proposal scores below a walled one), and how
//! often the lowest-scoring proposal is wall-free.
//!
//! `cargo run --release -p ipso-steer --example cpi_walls -- [POLICY_DIR] [SITUATIONS] [DRAWS]`

use ipso_envs::maze::MazeLayout;
use ipso_envs::maze::collision::segment_hits_wall;
use ipso_policy::DiffusionPolicy;
use ipso_steer::alignment::{AlignmentConfig, alignment_cost};
use ipso_steer::maze::radial_proposals;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// True when the executed part (`steps` moves from `from`) of raw displacements `seq` enters a
/// wall, starting at `pos`.
fn enters_wall(layout: &MazeLayout, seq: &[f32], pos: [f64; 2], from: usize, steps: usize) -> bool {
    let mut p = pos;
    for a in seq.chunks_exact(2).skip(from).take(steps) {
        let q = [p[0] + a[0] as f64, p[1] + a[1] as f64];
        if segment_hits_wall(layout, p, q, 0.0) {
            return true;
        }
        p = q;
    }
    false
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args.get(1).map_or("models/maze", String::as_str);
    let situations: usize = args.get(2).map_or(Ok(40), |s| s.parse())?;
    let draws: usize = args.get(3).map_or(Ok(8), |s| s.parse())?;
    let p = DiffusionPolicy::load(std::path::Path::new(dir))?;
    let layout = MazeLayout::large();
    let free = layout.free_cells();
    let (h, from, ta) = (p.horizon(), p.meta.obs_steps - 1, p.meta.action_steps);
    let levels = [0.001, 0.01, 0.05, 0.1, 0.2, 0.5];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // Per level: pairs won, pairs compared, argmin wall-free count.
    let mut auc = vec![(0.0f64, 0.0f64, 0usize); levels.len()];
    let mut walled_share = 0.0;
    for _ in 0..situations {
        let start = free[rng.random_range(0..free.len())];
        let goal = free[rng.random_range(0..free.len())];
        let pos = MazeLayout::centre(start);
        let g = MazeLayout::centre(goal);
        let obs: Vec<f32> = (0..p.meta.obs_steps)
            .flat_map(|_| [pos[0] as f32, pos[1] as f32, g[0] as f32, g[1] as f32])
            .collect();
        let cond = p.normalize_obs(&obs)?;
        let raw = radial_proposals(64, h, &[0.1, 0.15], 3, 0.03, &mut rng);
        let walled: Vec<bool> = raw
            .iter()
            .map(|s| enters_wall(&layout, s, pos, from, ta))
            .collect();
        walled_share += walled.iter().filter(|&&w| w).count() as f64 / walled.len() as f64;
        let mut flat: Vec<f32> = raw.iter().flatten().copied().collect();
        p.normalize_actions(&mut flat);
        for (li, &level) in levels.iter().enumerate() {
            let cfg = AlignmentConfig {
                noise_level: level,
                draws,
                common_noise: true,
            };
            let c = alignment_cost(&p, &cond, &flat, &cfg, &mut rng);
            for (i, &wi) in walled.iter().enumerate() {
                for (j, &wj) in walled.iter().enumerate() {
                    if !wi && wj {
                        auc[li].1 += 1.0;
                        auc[li].0 += match c[i].total_cmp(&c[j]) {
                            std::cmp::Ordering::Less => 1.0,
                            std::cmp::Ordering::Equal => 0.5,
                            std::cmp::Ordering::Greater => 0.0,
                        };
                    }
                }
            }
            let best = (0..c.len()).min_by(|&x, &y| c[x].total_cmp(&c[y])).unwrap();
            auc[li].2 += usize::from(!walled[best]);
        }
    }
    println!(
        "{situations} situations, 64 radial proposals each, K = {draws}; {:.0} % of the proposals enter a wall within {ta} steps",
        100.0 * walled_share / situations as f64
    );
    println!("| t̂ | AUC wall-free < walled | lowest C_π is wall-free |");
    println!("|---|---|---|");
    for (li, &level) in levels.iter().enumerate() {
        let (won, n, top) = auc[li];
        println!(
            "| {level} | {:.3} | {top}/{situations} |",
            if n > 0.0 { won / n } else { f64::NAN }
        );
    }
    Ok(())
}
