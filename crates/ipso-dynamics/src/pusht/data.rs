//! Training transitions `(obs_{t-1}, obs_t, action_t) → obs_{t+1}` for the keypoint model:
//! from the human demonstrations (seeded episode hold-out) and from scripted pushes in the
//! Rust simulator (seeded; each episode approaches the block and pushes it, so contacts are
//! well covered).

use super::OBS_DIM;
use ipso_data::pusht::PushTDataset;
use ipso_data::windows::split_episodes;
use ipso_envs::pusht::shape::P2;
use ipso_envs::pusht::{PushT, PushTParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A set of transitions, each array row-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Transitions {
    /// obs_{t-1} (N, 20); equal to obs_t at an episode's first step.
    pub prev: Vec<f32>,
    /// obs_t (N, 20).
    pub cur: Vec<f32>,
    /// action_t (N, 2).
    pub action: Vec<f32>,
    /// obs_{t+1} (N, 20).
    pub next: Vec<f32>,
}

impl Transitions {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.action.len() / 2
    }

    /// True when there is none.
    pub fn is_empty(&self) -> bool {
        self.action.is_empty()
    }

    /// Append one episode's observations (T, 20) and actions (at least T − 1, 2).
    pub fn push_episode(&mut self, obs: &[[f32; OBS_DIM]], actions: &[[f32; 2]]) {
        for t in 0..obs.len().saturating_sub(1).min(actions.len()) {
            self.prev.extend_from_slice(&obs[t.saturating_sub(1)]);
            self.cur.extend_from_slice(&obs[t]);
            self.action.extend_from_slice(&actions[t]);
            self.next.extend_from_slice(&obs[t + 1]);
        }
    }

    /// Append all of `other`.
    pub fn extend(&mut self, other: &Transitions) {
        self.prev.extend_from_slice(&other.prev);
        self.cur.extend_from_slice(&other.cur);
        self.action.extend_from_slice(&other.action);
        self.next.extend_from_slice(&other.next);
    }

    /// Append `times` copies of `other`, one after another.
    pub fn extend_repeated(&mut self, other: &Transitions, times: usize) {
        for _ in 0..times {
            self.extend(other);
        }
    }
}

/// The held-out demonstration episodes: `fraction` of them, at least `min`, chosen by `seed`
/// (returns (train, held-out), both sorted).
pub fn holdout_split(n: usize, fraction: f64, min: usize, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let f = fraction.max(min as f64 / n.max(1) as f64 + 1e-9);
    split_episodes(n, f, seed)
}

/// Episode `i` of the dataset as keypoint observations and actions.
pub fn demo_episode(ds: &PushTDataset, i: usize) -> (Vec<[f32; OBS_DIM]>, Vec<[f32; 2]>) {
    let r = ds.episode_range(i).expect("episode index in range");
    let obs = r.clone().map(|t| ds.keypoint_obs(t)).collect();
    let act = r
        .map(|t| [ds.action[2 * t], ds.action[2 * t + 1]])
        .collect();
    (obs, act)
}

/// Transitions of the given demonstration episodes.
pub fn demo_transitions(ds: &PushTDataset, episodes: &[usize]) -> Transitions {
    let mut tr = Transitions::default();
    for &i in episodes {
        let (obs, act) = demo_episode(ds, i);
        tr.push_episode(&obs, &act);
    }
    tr
}

/// Settings of the simulated pushes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimDataConfig {
    /// Simulated episodes.
    pub episodes: usize,
    /// Env steps per episode.
    pub steps: usize,
    /// Seed (episode k uses a stream derived from it).
    pub seed: u64,
    /// Slowest target speed, px per step.
    pub min_speed: f64,
    /// Fastest target speed, px per step.
    pub max_speed: f64,
    /// Fraction of segments that wander to a random point instead of pushing.
    pub wander_fraction: f64,
}

impl Default for SimDataConfig {
    fn default() -> Self {
        Self {
            episodes: 1500,
            steps: 100,
            seed: 1,
            min_speed: 4.0,
            max_speed: 30.0,
            wander_fraction: 0.2,
        }
    }
}

/// Waypoints of one segment: approach behind the block, then push through it.
fn push_waypoints(rng: &mut ChaCha8Rng, env: &PushT) -> Vec<P2> {
    let cog = env.block_pose().apply(env.params().block_cog);
    let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let u = [th.cos(), th.sin()];
    let n = [-u[1], u[0]];
    // A lateral offset makes pushes turn the block as well as slide it.
    let lat: f64 = rng.random_range(-55.0..55.0);
    let back: f64 = rng.random_range(90.0..130.0);
    let through: f64 = rng.random_range(0.0..90.0);
    let at = |s: f64| {
        [
            cog[0] + s * u[0] + lat * n[0],
            cog[1] + s * u[1] + lat * n[1],
        ]
    };
    vec![at(-back), at(through)]
}

/// One simulated episode: random reset, then push or wander segments with targets marching
/// along the waypoints at a random speed, with small Gaussian jitter.
fn sim_episode(cfg: &SimDataConfig, params: &PushTParams, k: usize) -> Transitions {
    let mut rng =
        ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k as u64);
    let mut env = PushT::new(params.clone());
    let state = [
        rng.random_range(30.0..480.0),
        rng.random_range(30.0..480.0),
        rng.random_range(100.0..410.0),
        rng.random_range(100.0..410.0),
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    ];
    let mut obs = vec![to_f32(
        &env.reset_to_state(state).expect("finite").keypoints,
    )];
    let mut actions: Vec<[f32; 2]> = Vec::new();
    let mut target = env.agent().0;
    let mut waypoints: Vec<P2> = Vec::new();
    let mut speed = cfg.min_speed;
    while actions.len() < cfg.steps {
        if waypoints.is_empty() {
            speed = rng.random_range(cfg.min_speed..cfg.max_speed);
            waypoints = if rng.random::<f64>() < cfg.wander_fraction {
                vec![[rng.random_range(20.0..492.0), rng.random_range(20.0..492.0)]]
            } else {
                push_waypoints(&mut rng, &env)
            };
            waypoints.reverse();
            // Segments start from where the agent is (with a small lead at most).
            target = env.agent().0;
        }
        let w = *waypoints.last().expect("non-empty");
        let (dx, dy) = (w[0] - target[0], w[1] - target[1]);
        let d = (dx * dx + dy * dy).sqrt();
        if d <= speed {
            target = w;
            waypoints.pop();
        } else {
            target = [target[0] + speed * dx / d, target[1] + speed * dy / d];
        }
        let jitter = |rng: &mut ChaCha8Rng| 2.0 * rng.sample::<f64, _>(StandardNormal);
        let a = [
            (target[0] + jitter(&mut rng)).clamp(0.0, 512.0),
            (target[1] + jitter(&mut rng)).clamp(0.0, 512.0),
        ];
        let o = env.try_step(a).expect("finite action").obs;
        actions.push([a[0] as f32, a[1] as f32]);
        obs.push(to_f32(&o.keypoints));
    }
    let mut tr = Transitions::default();
    tr.push_episode(&obs, &actions);
    tr
}

/// One recorded episode, a line of an episodes file (`ipso eval pusht --episodes FILE`): the
/// keypoint observations from the reset on and the actions applied between them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedEpisode {
    /// Trial index in its run.
    pub trial: usize,
    /// Reset seed of the trial.
    pub env_seed: u32,
    /// Keypoint observations (T + 1, 20), the reset's first.
    pub obs: Vec<[f32; OBS_DIM]>,
    /// Actions (T, 2).
    pub actions: Vec<[f32; 2]>,
    /// Whether the trial succeeded; absent in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success: Option<bool>,
}

/// Every episode of an episodes file (JSON lines of [`RecordedEpisode`]), in file order,
/// checked: one more observation than actions, all values finite.
pub fn read_recorded_episodes(path: &std::path::Path) -> Result<Vec<RecordedEpisode>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read the episodes file {}: {e}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let at = |what: String| format!("{}:{}: {what}", path.display(), i + 1);
        let ep: RecordedEpisode =
            serde_json::from_str(line).map_err(|e| at(format!("not a recorded episode: {e}")))?;
        if ep.obs.len() != ep.actions.len() + 1 {
            return Err(at(format!(
                "{} observations for {} actions (need one more)",
                ep.obs.len(),
                ep.actions.len()
            )));
        }
        if ep
            .obs
            .iter()
            .flatten()
            .chain(ep.actions.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err(at("a value is not finite".to_string()));
        }
        out.push(ep);
    }
    Ok(out)
}

/// The transitions of every episode in an episodes file ([`read_recorded_episodes`]), in file
/// order.
pub fn recorded_transitions(path: &std::path::Path) -> Result<Transitions, String> {
    let mut tr = Transitions::default();
    for ep in read_recorded_episodes(path)? {
        tr.push_episode(&ep.obs, &ep.actions);
    }
    Ok(tr)
}

/// Round an observation to f32.
fn to_f32(o: &[f64; OBS_DIM]) -> [f32; OBS_DIM] {
    o.map(|v| v as f32)
}

/// Simulated transitions (episodes in parallel, concatenated in episode order).
pub fn sim_transitions(cfg: &SimDataConfig, params: &PushTParams) -> Transitions {
    let parts: Vec<Transitions> = (0..cfg.episodes)
        .into_par_iter()
        .map(|k| sim_episode(cfg, params, k))
        .collect();
    let mut tr = Transitions::default();
    for p in &parts {
        tr.extend(p);
    }
    tr
}

/// Fraction of transitions in which some block keypoint moved more than `eps` px.
pub fn block_moving_fraction(tr: &Transitions, eps: f32) -> f64 {
    let moved = tr
        .cur
        .chunks_exact(OBS_DIM)
        .zip(tr.next.chunks_exact(OBS_DIM))
        .filter(|(c, n)| {
            c[..18]
                .iter()
                .zip(&n[..18])
                .any(|(a, b)| (a - b).abs() > eps)
        })
        .count();
    moved as f64 / tr.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulated_pushes_are_seeded_and_move_the_block() {
        let cfg = SimDataConfig {
            episodes: 6,
            steps: 60,
            ..SimDataConfig::default()
        };
        let p = PushTParams::default();
        let a = sim_transitions(&cfg, &p);
        assert_eq!(a.len(), 6 * 60);
        assert_eq!(a, sim_transitions(&cfg, &p));
        let other = sim_transitions(
            &SimDataConfig {
                seed: 2,
                ..cfg.clone()
            },
            &p,
        );
        assert_ne!(a, other);
        // Contact is common: the block moves in a good share of the steps.
        let f = block_moving_fraction(&a, 0.05);
        assert!(f > 0.25, "block moved in only {f} of the steps");
        // Consecutive transitions chain: next of t is cur of t + 1 within an episode.
        assert_eq!(a.next[..20], a.cur[20..40]);
        assert_eq!(a.prev[20..40], a.cur[..20]);
    }

    #[test]
    fn holdout_has_at_least_the_minimum() {
        let (train, held) = holdout_split(206, 0.02, 4, 0);
        assert_eq!(held.len(), 4);
        assert_eq!(train.len(), 202);
        let (_, small) = holdout_split(50, 0.02, 4, 0);
        assert_eq!(small.len(), 4);
        assert_eq!(
            holdout_split(206, 0.02, 4, 0),
            holdout_split(206, 0.02, 4, 0)
        );
    }
}
