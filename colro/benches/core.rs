//! Criterion benchmarks of colro's hot paths: one Kalman measurement update,
//! the fused R (at the mean, and expected over the predicted position),
//! one NBO objective evaluation (eq. 4) and one planner decision, on the
//! seeded instances of `planner::exhaustive::instance` (the ones
//! `colro bench planner` measures). Run with `cargo bench -p colro-core`.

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

criterion_group!(benches, filter_update, nbo_evaluate, decisions);
criterion_main!(benches);
