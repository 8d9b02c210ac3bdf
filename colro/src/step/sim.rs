//! target-sim's step logic: ground truth and each UAV's noisy fixes.

use super::{Fix, Sense};
use crate::config::Settings;
use crate::linalg::{Cov, State, Vec2};
use crate::model::{TransitionModel, sample_process_noise};
use crate::rng::{self, Stream};
use crate::trace::{TruthRecord, TruthTarget};

/// Ground truth and sensing.
pub struct TargetSim {
    settings: Settings,
    seed: u64,
    k: u64,
    truth: Vec<State>,
    truth_rng: Stream,
    f: Cov,
    q: Cov,
}

impl TargetSim {
    pub fn new(settings: &Settings, seed: u64) -> Self {
        let truth = settings
            .launch
            .targets
            .iter()
            .map(|t| {
                State::from([
                    t.position[0],
                    t.position[1],
                    t.velocity[0],
                    t.velocity[1],
                    t.acceleration[0],
                    t.acceleration[1],
                ])
            })
            .collect();
        let dt = settings.launch.dt;
        TargetSim {
            settings: settings.clone(),
            seed,
            k: 0,
            truth,
            truth_rng: rng::stream(seed, "truth", 0),
            f: settings.motion.transition(dt),
            q: settings.motion.process_noise(dt),
        }
    }

    pub fn k(&self) -> u64 {
        self.k
    }

    pub fn truth_record(&self) -> TruthRecord {
        TruthRecord {
            k: self.k,
            targets: self
                .truth
                .iter()
                .enumerate()
                .map(|(l, x)| TruthTarget {
                    id: l as u32,
                    state: (*x).into(),
                })
                .collect(),
        }
    }

    /// What target-sim tells UAV i at the current step, every UAV being at
    /// `positions` (their last reports): its measurements from where it is,
    /// and whose beacons it hears ([`super::heard`]).
    pub fn sense(&self, i: usize, positions: &[Vec2]) -> Sense {
        Sense {
            k: self.k,
            fixes: self.fixes(i, positions[i]),
            heard: super::heard(&self.settings, i, positions),
        }
    }

    /// [`Self::sense`] for tests that place one UAV only: it hears every
    /// peer.
    #[cfg(test)]
    pub fn sense_at(&self, i: usize, position: Vec2) -> Sense {
        Sense {
            k: self.k,
            fixes: self.fixes(i, position),
            heard: crate::low_bits(self.settings.n()) & !(1 << i),
        }
    }

    /// UAV i's measurements at the current step from `position`. Each UAV's
    /// noise comes from its own stream, drawn at step k afresh from
    /// (seed, "sensor", i·2^20 + k), so that a UAV missing a step (a fault)
    /// does not shift anybody's later draws.
    fn fixes(&self, i: usize, position: Vec2) -> Vec<Fix> {
        let mut r = rng::stream(self.seed, "sensor", ((i as u64) << 20) + self.k);
        self.truth
            .iter()
            .enumerate()
            .filter_map(|(l, x)| {
                let p = Vec2::new(x[0], x[1]);
                self.settings.sensor.in_range(position, p).then(|| Fix {
                    target: l as u32,
                    z: self.settings.sensor.sample(position, p, &mut r),
                })
            })
            .collect()
    }

    /// Truth to the next step, through the motion model with process noise.
    pub fn advance(&mut self) {
        for x in &mut self.truth {
            let v = sample_process_noise(&self.q, &mut self.truth_rng);
            *x = self.f * *x + v;
        }
        self.k += 1;
    }
}
