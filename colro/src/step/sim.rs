//! target-sim's step logic: ground truth and each UAV's noisy fixes.

use super::{Fix, Sense};
use crate::config::{Association, MAX_TARGETS};
use crate::linalg::{Cov, State, Vec2};
use crate::model::{TransitionModel, sample_process_noise};
use crate::rng::{self, Stream};
use crate::settings::Settings;
use crate::trace::{TruthRecord, TruthTarget};

/// The most detections a scan carries (the wire's slots).
pub const MAX_DETECTIONS: usize = MAX_TARGETS;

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

    /// Whether target l exists at the current step.
    fn alive(&self, l: usize) -> bool {
        self.settings.launch.targets[l].alive(self.k)
    }

    /// The truth of the current step: the targets that exist at it.
    pub fn truth_record(&self) -> TruthRecord {
        TruthRecord {
            k: self.k,
            targets: self
                .truth
                .iter()
                .enumerate()
                .filter(|(l, _)| self.alive(*l))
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
            heard: crate::AgentSet::first(self.settings.n()).without(i),
        }
    }

    /// UAV i's measurements at the current step from `position`. Each UAV's
    /// noise comes from its own stream, drawn at step k afresh from
    /// (seed, "sensor", i·2^20 + k), so that a UAV missing a step (a fault)
    /// does not shift anybody's later draws. With a detection probability
    /// below 1, whether each target in range is detected is drawn from a
    /// stream of its own, (seed, "detect", i·2^20 + k), after the noise of
    /// every target in range is: a detected target's fix is the one it has
    /// with every target detected, and a sensor that always detects draws
    /// nothing more. With `sensor.association = "unknown"` the ids are
    /// dropped, a Poisson number of false detections (mean
    /// `clutter-per-scan`, uniform over the disc of `clutter-radius` around
    /// the UAV) is drawn from (seed, "clutter", i·2^20 + k), and the scan is
    /// shuffled by (seed, "shuffle", i·2^20 + k).
    fn fixes(&self, i: usize, position: Vec2) -> Vec<Fix> {
        let key = ((i as u64) << 20) + self.k;
        let mut r = rng::stream(self.seed, "sensor", key);
        let sensor = &self.settings.sensor;
        let mut fixes: Vec<Fix> = self
            .truth
            .iter()
            .enumerate()
            .filter_map(|(l, x)| {
                let p = Vec2::new(x[0], x[1]);
                (self.alive(l) && sensor.in_range(position, p)).then(|| Fix {
                    target: Some(l as u32),
                    z: sensor.sample(position, p, &mut r),
                })
            })
            .collect();
        if !sensor.always_detects() {
            let mut d = rng::stream(self.seed, "detect", key);
            fixes.retain(|f| {
                let x = &self.truth[f.target.expect("labelled here") as usize];
                let pd = sensor.detection_probability(position, Vec2::new(x[0], x[1]));
                rng::uniform01(&mut d) < pd
            });
        }
        let cfg = &self.settings.launch.sensor;
        if cfg.association == Association::Known {
            return fixes;
        }
        for f in fixes.iter_mut() {
            f.target = None;
        }
        if cfg.clutter_per_scan > 0.0 {
            let radius = cfg
                .clutter_radius
                .or(cfg.max_range)
                .expect("validated: clutter has an area");
            let mut c = rng::stream(self.seed, "clutter", key);
            // A scan reports at most MAX_DETECTIONS returns, the targets'
            // first (stronger than clutter's): the count is capped.
            let room = MAX_DETECTIONS.saturating_sub(fixes.len()) as u64;
            for _ in 0..rng::poisson(&mut c, cfg.clutter_per_scan).min(room) {
                // Uniform over the disc: the radius's square is uniform.
                let rho = radius * rng::uniform01(&mut c).sqrt();
                let phi = std::f64::consts::TAU * rng::uniform01(&mut c);
                fixes.push(Fix {
                    target: None,
                    z: position + Vec2::new(rho * phi.cos(), rho * phi.sin()),
                });
            }
        }
        rng::shuffle(&mut rng::stream(self.seed, "shuffle", key), &mut fixes);
        fixes
    }

    /// Truth to the next step, through the motion model with process noise:
    /// the targets that exist at this step and the next (one appearing
    /// next step does so where its launch file puts it; the draws are the
    /// moving targets', in order).
    pub fn advance(&mut self) {
        let targets = &self.settings.launch.targets;
        for (x, t) in self.truth.iter_mut().zip(targets) {
            if t.alive(self.k) && t.alive(self.k + 1) {
                let v = sample_process_noise(&self.q, &mut self.truth_rng);
                *x = self.f * *x + v;
            }
        }
        self.k += 1;
    }
}

/// Whether a done's state at k+1 is one a UAV can reach from its state at
/// k, `from` (position, velocity): finite, its speed at most the larger of
/// `uav.v-max` and its speed at k (a UAV started faster brakes down to
/// v-max: docs/model.md, "Collision freedom"), and its position at most that
/// speed times dt away (each with a relative margin of 1e-9 for round-off).
/// target-sim checks every done by it on arrival: a forged one (a NaN, a
/// jump) never moves a UAV or its sensing.
pub fn plausible_done(
    settings: &Settings,
    from: (Vec2, Vec2),
    position: Vec2,
    velocity: Vec2,
) -> bool {
    let l = &settings.launch;
    let top = l.uav.v_max.max(from.1.norm()) * (1.0 + 1e-9);
    let finite = position
        .iter()
        .chain(velocity.iter())
        .all(|v| v.is_finite());
    finite && velocity.norm() <= top && (position - from.0).norm() <= top * l.dt + 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_done_is_plausible_within_one_step_of_top_speed() {
        // v-max 35 m/s, dt 1 s (the defaults): from the origin, a UAV can
        // be 35 m away at 35 m/s; not 35.001 m, not at 36 m/s, not NaN.
        let s = crate::settings::parse("t.toml", crate::step::agent::tests::LAUNCH, &[]).unwrap();
        let o = (Vec2::zeros(), Vec2::zeros());
        let ok = |p: Vec2, v: Vec2| plausible_done(&s, o, p, v);
        assert!(ok(Vec2::new(21.0, 28.0), Vec2::new(21.0, 28.0)));
        assert!(!ok(Vec2::new(35.001, 0.0), Vec2::new(35.0, 0.0)));
        assert!(!ok(Vec2::new(1.0, 0.0), Vec2::new(36.0, 0.0)));
        assert!(!ok(Vec2::new(f64::NAN, 0.0), Vec2::zeros()));
        assert!(!ok(Vec2::zeros(), Vec2::new(0.0, f64::INFINITY)));
        // Started at 50 m/s, over v-max: it may still be at 44 m/s (a_max
        // 6 m/s² took 6 off) and 44 m on; not faster than it was.
        let fast = (Vec2::zeros(), Vec2::new(50.0, 0.0));
        assert!(plausible_done(
            &s,
            fast,
            Vec2::new(44.0, 0.0),
            Vec2::new(44.0, 0.0)
        ));
        assert!(!plausible_done(
            &s,
            fast,
            Vec2::new(44.0, 0.0),
            Vec2::new(51.0, 0.0)
        ));
        // dt 0.5 s: 17.5 m.
        let half = crate::settings::parse(
            "t.toml",
            crate::step::agent::tests::LAUNCH,
            &["dt=0.5".into()],
        )
        .unwrap();
        assert!(plausible_done(
            &half,
            o,
            Vec2::new(17.5, 0.0),
            Vec2::new(35.0, 0.0)
        ));
        assert!(!plausible_done(
            &half,
            o,
            Vec2::new(17.6, 0.0),
            Vec2::new(35.0, 0.0)
        ));
    }

    #[test]
    fn a_sensor_that_misses_drops_fixes_at_its_rate_and_keeps_the_others_as_they_were() {
        let launch = crate::step::agent::tests::LAUNCH;
        let always = crate::settings::parse("t.toml", launch, &[]).unwrap();
        let half = crate::settings::parse(
            "t.toml",
            launch,
            &["sensor.detection-probability=0.5".into()],
        )
        .unwrap();
        let (mut a, mut h) = (TargetSim::new(&always, 7), TargetSim::new(&half, 7));
        let at = Vec2::new(100.0, -50.0);
        let (mut offered, mut detected) = (0usize, 0usize);
        for _ in 0..200 {
            let (all, some) = (a.sense_at(0, at).fixes, h.sense_at(0, at).fixes);
            offered += all.len();
            detected += some.len();
            // Each fix detected is the one the sensor that always detects
            // has of that target at that step.
            for f in &some {
                let same = all.iter().find(|g| g.target == f.target).unwrap();
                assert_eq!(same.z, f.z);
            }
            a.advance();
            h.advance();
        }
        // Binomial(offered, ½): within 4 standard deviations, √offered / 2
        // each, of offered / 2.
        let (mean, sd) = (offered as f64 / 2.0, (offered as f64).sqrt() / 2.0);
        assert!(offered >= 200, "{offered}");
        assert!(
            (detected as f64 - mean).abs() <= 4.0 * sd,
            "{detected} of {offered}"
        );
    }

    #[test]
    fn a_target_exists_from_its_appear_step_to_the_one_before_it_vanishes() {
        // Target 0 of the agent tests' file, there from step 2 to step 4
        // (vanish 5): in the truth and detected only then, and at step 2
        // where the file puts it.
        let launch = crate::step::agent::tests::LAUNCH;
        let s = crate::settings::parse("t.toml", launch, &[]).unwrap();
        let t = &s.launch.targets[0];
        let set = format!(
            "targets=[{{ id = 0, position = [{:?}, {:?}], velocity = [{:?}, {:?}], appear = 2, vanish = 5 }}]",
            t.position[0], t.position[1], t.velocity[0], t.velocity[1]
        );
        let s = crate::settings::parse("t.toml", launch, &[set]).unwrap();
        assert_eq!(s.m(), 1, "the file has one target");
        let mut sim = TargetSim::new(&s, 3);
        let at = Vec2::new(100.0, -50.0);
        for k in 0..7u64 {
            let there = (2..5).contains(&k);
            let truth = sim.truth_record();
            assert_eq!(truth.targets.len(), usize::from(there), "k = {k}");
            assert_eq!(
                sim.sense_at(0, at).fixes.len(),
                usize::from(there),
                "k = {k}"
            );
            if k == 2 {
                let x = truth.targets[0].state;
                assert_eq!(
                    [x[0], x[1], x[2], x[3]],
                    [t.position[0], t.position[1], t.velocity[0], t.velocity[1]]
                );
            }
            sim.advance();
        }
    }
}
