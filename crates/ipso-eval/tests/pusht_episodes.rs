//! A recorded PushT episode (`ipso eval pusht --episodes`) is the trial itself: replaying its
//! actions from the same reset in a fresh simulator gives its observations again, and the
//! dynamics data reads it back as one transition per action.

use ipso_dynamics::pusht::data::recorded_transitions;
use ipso_envs::pusht::{PushT, PushTParams};
use ipso_eval::pusht::{
    EnvSeeds, PolicyInput, PushTRunOptions, make_pusht_trials, recorded_episode, run_pusht_trial,
};
use ipso_policy::error::PolicyError;
use ipso_steer::controller::{Context, Controller, Decision};

/// Drives the agent around a square, 4 targets per call, whatever it observes.
struct Square(usize);

impl Controller for Square {
    fn name(&self) -> &str {
        "square"
    }

    fn decide(&mut self, _ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let corners = [
            [150.0f32, 150.0],
            [350.0, 150.0],
            [350.0, 350.0],
            [150.0, 350.0],
        ];
        let actions: Vec<f32> = (0..4).flat_map(|k| corners[(self.0 + k) % 4]).collect();
        self.0 += 1;
        Ok(Decision {
            actions: actions.clone(),
            samples: vec![actions],
            planned: false,
        })
    }
}

#[test]
fn a_recorded_episode_replays_to_its_own_observations() {
    let trial = make_pusht_trials(1, 3, EnvSeeds::Random, None).unwrap()[0];
    let mut env = PushT::new(PushTParams::default());
    let opts = PushTRunOptions {
        obs_steps: 2,
        input: PolicyInput::Keypoints,
        seed: 3,
        keep_scenes: true,
    };
    let (rec, trace) = run_pusht_trial(&mut env, &trial, &mut Square(0), &opts).unwrap();
    let ep = recorded_episode(&rec, &trace.scenes);
    assert_eq!((ep.trial, ep.env_seed), (0, trial.env_seed));
    assert_eq!(ep.success, Some(rec.success));
    assert_eq!(ep.actions.len(), rec.steps);
    assert_eq!(ep.obs.len(), rec.steps + 1);
    let mut fresh = PushT::new(PushTParams::default());
    let first = fresh.try_reset(trial.env_seed as u64).unwrap();
    let f32s = |o: &[f64]| o.iter().map(|&v| v as f32).collect::<Vec<_>>();
    assert_eq!(f32s(&first.keypoints), ep.obs[0].to_vec());
    for (a, want) in ep.actions.iter().zip(&ep.obs[1..]) {
        let o = fresh.try_step([a[0] as f64, a[1] as f64]).unwrap().obs;
        assert_eq!(f32s(&o.keypoints), want.to_vec());
    }
    // Several calls' worth, and the agent went round: not a trivial episode.
    assert!(rec.steps > 8, "{} steps", rec.steps);
    let agents: Vec<[f32; 2]> = ep.obs.iter().map(|o| [o[18], o[19]]).collect();
    assert!(agents.iter().any(|a| a[0] > 300.0) && agents.iter().any(|a| a[0] < 200.0));

    // Written as JSON lines, it reads back as one transition per action; a line with one
    // observation too few is refused by name.
    let dir = std::env::temp_dir().join(format!("ipso-episodes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("episodes.jsonl");
    let line = serde_json::to_string(&ep).unwrap();
    std::fs::write(&file, format!("{line}\n{line}\n")).unwrap();
    let tr = recorded_transitions(&file).unwrap();
    assert_eq!(tr.len(), 2 * rec.steps);
    assert_eq!(tr.next[..20], ep.obs[1]);
    assert_eq!(tr.action[..2], ep.actions[0]);
    let mut short = ep.clone();
    short.obs.pop();
    std::fs::write(&file, serde_json::to_string(&short).unwrap()).unwrap();
    let err = recorded_transitions(&file).unwrap_err();
    assert!(
        err.contains("episodes.jsonl:1") && err.contains("need one more"),
        "{err}"
    );
    std::fs::write(&file, "{\"trial\": 0}\n").unwrap();
    assert!(
        recorded_transitions(&file)
            .unwrap_err()
            .contains("not a recorded episode")
    );
}
