//! What does C_π tell apart on PushT? For the recorded planning states of `ipso bench ipso`
//! (replans in which IPSO's checked draw was predicted to touch the obstacle), score the
//! policy's own draws and IPSO's 64 radial proposals with C_π at several noise levels t̂, and
//! report (a) how well each level separates the policy's draws from the proposals (AUC: the
//! chance that a draw scores below a proposal; 0.5 = no better than chance) and (b) whether C_π
//! sees the obstacle, which the policy never saw (AUC of proposals whose executed targets keep
//! the agent clear of the disc against those that do not: 0.5 is what it should be).
//!
//! `cargo run --release -p ipso-steer --example cpi_pusht -- [POLICY_DIR] [STATES] [DRAWS]`

use ipso_dynamics::pusht::agent_of;
use ipso_envs::pusht::{Obstacle, PushTParams};
use ipso_policy::DiffusionPolicy;
use ipso_steer::alignment::{AlignmentConfig, alignment_cost};
use ipso_steer::cost::{ProposalSpec, radial_targets};
use ipso_steer::ipso::IpsoConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::cmp::Ordering;

/// Pairs won (score of `low` below `high`, ties half) and pairs compared.
fn pairs_below(low: &[f64], high: &[f64]) -> (f64, f64) {
    let mut won = 0.0;
    for a in low {
        for b in high {
            won += match a.total_cmp(b) {
                Ordering::Less => 1.0,
                Ordering::Equal => 0.5,
                Ordering::Greater => 0.0,
            };
        }
    }
    (won, (low.len() * high.len()) as f64)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args.get(1).map_or("models/pusht", String::as_str);
    let states_path = args
        .get(2)
        .map_or("bench/states/pusht.json", String::as_str);
    let draws: usize = args.get(3).map_or(Ok(8), |s| s.parse())?;
    let p = DiffusionPolicy::load(std::path::Path::new(dir))?;
    let states: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(states_path)?)?;
    let states = states["states"]
        .as_array()
        .ok_or("the states file has no `states` list")?;
    let ipso = IpsoConfig::pusht();
    let (h, from) = (p.horizon(), p.meta.obs_steps - 1);
    let spec = ProposalSpec {
        count: ipso.proposals,
        speeds: &ipso.speeds,
        noise_rounds: ipso.noise_rounds,
        noise_std: ipso.noise_std,
        from,
    };
    let agent_radius = PushTParams::default().agent_radius;
    let levels = [0.001, 0.01, 0.05, 0.1, 0.2, 0.5];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // Per level: (draws below proposals: won, compared), (clear below hitting: won, compared).
    let mut auc = vec![[(0.0f64, 0.0f64); 2]; levels.len()];
    let mut hitting_share = 0.0;
    for s in states {
        let obs: Vec<f32> = serde_json::from_value(s["obs_history"].clone())?;
        let plan_state: Vec<f64> = serde_json::from_value(s["plan_state"].clone())?;
        let discs: Vec<Obstacle> = serde_json::from_value(s["obstacles"].clone())?;
        let cond = p.normalize_obs(&obs)?;
        let mut drawn = p.sample_from_condition(&cond, draws, &mut rng);
        let proposals = radial_targets(agent_of(&plan_state).0, &spec, h, &mut rng);
        let hits: Vec<bool> = proposals
            .iter()
            .map(|q| {
                q.chunks_exact(2).skip(from).any(|t| {
                    let target = [t[0] as f64, t[1] as f64];
                    discs
                        .iter()
                        .any(|o| o.signed_distance(target) < agent_radius)
                })
            })
            .collect();
        hitting_share += hits.iter().filter(|&&x| x).count() as f64 / hits.len() as f64;
        p.normalize_actions(&mut drawn);
        let mut flat: Vec<f32> = proposals.iter().flatten().copied().collect();
        p.normalize_actions(&mut flat);
        for (li, &level) in levels.iter().enumerate() {
            let cfg = AlignmentConfig {
                noise_level: level,
                ..AlignmentConfig::default()
            };
            let mut both = drawn.clone();
            both.extend_from_slice(&flat);
            let c = alignment_cost(&p, &cond, &both, &cfg, &mut rng);
            let (of_draws, of_proposals) = c.split_at(draws);
            let (w, n) = pairs_below(of_draws, of_proposals);
            auc[li][0].0 += w;
            auc[li][0].1 += n;
            let clear: Vec<f64> = (0..hits.len())
                .filter(|&i| !hits[i])
                .map(|i| of_proposals[i])
                .collect();
            let hitting: Vec<f64> = (0..hits.len())
                .filter(|&i| hits[i])
                .map(|i| of_proposals[i])
                .collect();
            let (w, n) = pairs_below(&clear, &hitting);
            auc[li][1].0 += w;
            auc[li][1].1 += n;
        }
    }
    println!(
        "{} recorded states, {draws} policy draws and {} radial proposals each; {:.0} % of the \
         proposals bring the agent onto the disc",
        states.len(),
        ipso.proposals,
        100.0 * hitting_share / states.len() as f64
    );
    println!("| t̂ | AUC draws < proposals | AUC clear < onto the disc |");
    println!("|---|---|---|");
    let ratio = |(w, n): (f64, f64)| if n > 0.0 { w / n } else { f64::NAN };
    for (li, &level) in levels.iter().enumerate() {
        println!(
            "| {level} | {:.3} | {:.3} |",
            ratio(auc[li][0]),
            ratio(auc[li][1])
        );
    }
    Ok(())
}
