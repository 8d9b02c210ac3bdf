//! Criterion benchmarks of colro's hot paths: one Kalman measurement update,
//! the fused R (at the mean, and expected over the predicted position),
//! one NBO objective evaluation (eq. 4) and one planner decision, on the
//! seeded instances of `planner::exhaustive::instance` (the ones
//! `colro bench planner` measures), and one agent's association at a step. Run with `cargo bench -p colro-core`.

use std::hint::black_box;

use colro_core::config::{DpCfg, PsoCfg};
use colro_core::filter::{self, Gaussian};
use colro_core::linalg::{Cov, State, Vec2};
use colro_core::nbo::Plan;
use colro_core::planner::dp::Dp;
use colro_core::planner::exhaustive::instance;
use colro_core::planner::pso::Pso;
use colro_core::planner::{LinkPolicy, Planner};
use colro_core::rng::stream;
use colro_core::sensor::{FusionR, SensorModel};
use criterion::{Criterion, criterion_group, criterion_main};

fn filter_update(c: &mut Criterion) {
    let g = Gaussian {
        mean: State::from([10.0, -5.0, 20.0, 3.0, 0.1, 0.0]),
        cov: Cov::from_diagonal(&State::from([25.0, 25.0, 4.0, 4.0, 0.1, 0.1])),
    };
    let r = SensorModel::default().covariance(Vec2::new(-300.0, 100.0), Vec2::zeros());
    let z = Vec2::new(12.0, -4.0);
    c.bench_function("filter_update", |b| {
        b.iter(|| filter::update(black_box(&g), black_box(&z), black_box(&r)))
    });
    let f = colro_core::model::TransitionModel::transition(
        &colro_core::model::ConstantAcceleration { q: 1e-3 },
        1.0,
    );
    let q = colro_core::model::TransitionModel::process_noise(
        &colro_core::model::ConstantAcceleration { q: 1e-3 },
        1.0,
    );
    c.bench_function("filter_predict", |b| {
        b.iter(|| filter::predict(black_box(&g), black_box(&f), black_box(&q)))
    });
    // The R a fix is fused with: at the predicted mean, and its expectation
    // over the predicted position (the default), for a UAV 20 m from the
    // target inside the r0 = 50 m floor (the study scenarios' steady state).
    let spread = filter::position_cov(&g.cov);
    let (s, t) = (Vec2::new(14.0, -14.0), Vec2::zeros());
    for (name, fusion_r) in [("r_mean", FusionR::Mean), ("r_expected", FusionR::Expected)] {
        let m = SensorModel {
            r0: 50.0,
            fusion_r,
            ..SensorModel::default()
        };
        c.bench_function(&format!("sensor_{name}"), |b| {
            b.iter(|| {
                black_box(&m).fusion_covariance(black_box(s), black_box(t), black_box(&spread))
            })
        });
    }
}

fn nbo_evaluate(c: &mut Criterion) {
    for n in [3usize, 9] {
        let prob = instance(n, 6, 0);
        let plan = Plan::empty().with_links(6, prob.available);
        c.bench_function(&format!("nbo_evaluate_n{n}_h6"), |b| {
            b.iter(|| black_box(&prob).evaluate(black_box(&plan)))
        });
    }
}

fn decisions(c: &mut Criterion) {
    let mut g = c.benchmark_group("decision");
    g.sample_size(20);
    for n in [3usize, 9] {
        let prob = instance(n, 6, 0);
        let mut dp = Dp::from_cfg(&DpCfg::default(), 150.0);
        g.bench_function(format!("dp_n{n}_h6"), |b| {
            b.iter(|| {
                let mut rng = stream(1, "planner", 0);
                dp.plan(black_box(&prob), LinkPolicy::Free, &mut rng, None)
            })
        });
    }
    let prob = instance(3, 6, 0);
    let mut pso = Pso::from_cfg(&PsoCfg::default(), 150.0);
    g.bench_function("pso_n3_h6", |b| {
        b.iter(|| {
            let mut rng = stream(1, "planner", 0);
            pso.plan(black_box(&prob), LinkPolicy::Free, &mut rng, None)
        })
    });
    g.finish();
}

/// One agent's association and filtering at a step of n = 9 UAVs and
/// m = 5 targets with 10 false detections per scan (issue 33's case): its
/// own scan (5 detections of targets and 10 of clutter, shuffled) and 8
/// peers' (5 each: a peer shares the detections of its confirmed tracks),
/// against its 5 confirmed tracks, then the step's track management.
fn association(c: &mut Criterion) {
    use colro_core::config::{Management, TrackerAssociation};
    use colro_core::rng::{shuffle, uniform01};
    use colro_core::tracker::{Detection, Tracker, TrackerRules, gate_threshold};
    let sensor = SensorModel::default();
    let uav = Vec2::new(0.0, -300.0);
    let targets: Vec<Vec2> = (0..5)
        .map(|l| Vec2::new(150.0 * l as f64 - 300.0, 0.0))
        .collect();
    let start = |d: &Detection| {
        let mut cov = Cov::from_diagonal(&State::from([0.0, 0.0, 100.0, 100.0, 1.0, 1.0]));
        cov.fixed_view_mut::<2, 2>(0, 0).copy_from(&d.r);
        Gaussian {
            mean: State::from([d.z[0], d.z[1], 0.0, 0.0, 0.0, 0.0]),
            cov,
        }
    };
    let pd = |_: Vec2| 0.9;
    let mut rng = stream(3, "bench-association", 0);
    let detect = |p: Vec2, rng: &mut colro_core::rng::Stream| Detection {
        sender: 0,
        z: sensor.sample(uav, p, rng),
        r: sensor.covariance(uav, p),
    };
    for (name, association) in [
        ("gnn", TrackerAssociation::Gnn),
        ("jpda", TrackerAssociation::Jpda),
    ] {
        let rules = TrackerRules {
            association,
            management: Management::Score,
            gate: gate_threshold(0.999),
            gate_probability: 0.999,
            confirm: (2, 3),
            delete_after: 5,
            clutter_density: 10.0 / (std::f64::consts::PI * 1e6),
            slots: 5,
        };
        let mut tracker = Tracker::new(rules);
        for _ in 0..5 {
            let scan: Vec<Detection> = targets.iter().map(|&p| detect(p, &mut rng)).collect();
            tracker.scan(&scan, true, &pd, &start);
            tracker.conclude();
        }
        let mut own: Vec<Detection> = targets.iter().map(|&p| detect(p, &mut rng)).collect();
        for _ in 0..10 {
            let (r, a) = (
                1000.0 * uniform01(&mut rng).sqrt(),
                std::f64::consts::TAU * uniform01(&mut rng),
            );
            let z = uav + Vec2::new(r * a.cos(), r * a.sin());
            own.push(Detection {
                sender: 0,
                z,
                r: sensor.covariance(uav, z),
            });
        }
        shuffle(&mut rng, &mut own);
        let peers: Vec<Vec<Detection>> = (1..9)
            .map(|j| {
                targets
                    .iter()
                    .map(|&p| Detection {
                        sender: j,
                        ..detect(p, &mut rng)
                    })
                    .collect()
            })
            .collect();
        c.bench_function(&format!("association_{name}_n9_m5_c10"), |b| {
            b.iter(|| {
                let mut t = tracker.clone();
                t.scan(black_box(&own), true, &pd, &start);
                for p in &peers {
                    t.scan(black_box(p), false, &pd, &start);
                }
                t.conclude()
            })
        });
    }
}

criterion_group!(benches, filter_update, nbo_evaluate, decisions, association);
criterion_main!(benches);
