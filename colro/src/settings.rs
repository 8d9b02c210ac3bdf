//! A launch file's text turned into [`Settings`]: parsed (with `--set`
//! overrides), each section validated, and the whole checked across
//! sections, before anything is spawned. Errors name the file, the key and
//! where the file sets it (`diagnose`).
//!
//! colro does no file IO: callers read the text and pass the file name for
//! error messages.

use crate::config::error::ConfigError;
use crate::config::*;
use crate::linalg::Vec2;
use crate::model::{ConstantAcceleration, ConstantVelocity, Motion};
use crate::sensor::SensorModel;

mod diagnose;
use diagnose::{blame, moved, placed, syntax};

/// Validated settings: what every process runs on.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub launch: Launch,
    pub motion: Motion,
    pub sensor: SensorModel,
    pub network: crate::network::Network,
    pub fusion: crate::fusion::Fusion,
}

impl Settings {
    pub fn n(&self) -> usize {
        self.launch.uavs.len()
    }
    pub fn m(&self) -> usize {
        self.launch.targets.len()
    }
    pub fn uav_start(&self, i: usize) -> (Vec2, Vec2) {
        let u = &self.launch.uavs[i];
        (Vec2::from(u.position), Vec2::from(u.velocity))
    }
    /// The resolved launch file, as TOML (saved into the run directory).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.launch).expect("a validated launch serializes")
    }
}

/// How a `--set` is written, for one of `key` that is not.
pub fn set_form(key: &str) -> String {
    format!("a --set takes KEY=VALUE as one argument: `--set {key}=VALUE`")
}

/// An error of a check made outside this module on settings parsed from
/// `text` (the transport's, msgs'), at the place the file sets its key.
pub fn place(e: ConfigError, text: &str, overrides: &[String]) -> ConfigError {
    placed(e, text, overrides)
}

/// Parse and validate a launch file's text; `file` names it in errors.
pub fn parse(file: &str, text: &str, overrides: &[String]) -> Result<Settings, ConfigError> {
    let base: toml::Table = toml::from_str(text).map_err(|e| syntax(file, text, &e))?;
    moved(file, text, &base, overrides)?;
    let mut value = base.clone();
    for arg in overrides {
        apply_override(&mut value, arg)?;
    }
    let launch: Launch = match value.try_into() {
        Ok(l) => l,
        Err(e) => return Err(blame(file, text, &base, overrides, &e)),
    };
    validate(file, launch).map_err(|e| placed(e, text, overrides))
}

/// A resolved launch file colro wrote (a run's or a study's
/// `launch.toml`): as [`parse`], but the keys an older colro wrote at
/// their old places ([`crate::config::MOVED_KEYS`]) are read at their new
/// ones, so that runs and studies of before the move still open. Errors
/// then refer to the file as rewritten.
pub fn parse_saved(file: &str, text: &str) -> Result<Settings, ConfigError> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| syntax(file, text, &e))?;
    let mut moved_any = false;
    for (old, new) in crate::config::MOVED_KEYS {
        let (Some(old), Some(new)) = (old.strip_prefix("planner."), new.strip_prefix("planner."))
        else {
            continue;
        };
        let Some(toml::Value::Table(planner)) = table.get_mut("planner") else {
            break;
        };
        let Some(v) = planner.remove(old) else {
            continue;
        };
        let (sub, key) = new
            .split_once('.')
            .expect("a moved key goes into a sub-table");
        let entry = planner
            .entry(sub)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = entry {
            t.insert(key.to_string(), v);
        }
        moved_any = true;
    }
    if !moved_any {
        return parse(file, text, &[]);
    }
    let text = toml::to_string(&table).expect("a table read from TOML writes back");
    parse(file, &text, &[])
}

/// `--set key.path=value`: the value is parsed as a TOML value (so `0.01`,
/// `"dp"`, `[1, 2]` and `true` all work), falling back to a bare string.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let err = |reason: &str| ConfigError::Override {
        arg: arg.into(),
        reason: reason.into(),
    };
    let (key, raw) = arg.split_once('=').ok_or_else(|| {
        let key = arg.trim();
        err(&set_form(if key.is_empty() { "KEY" } else { key }))
    })?;
    let key = key.trim();
    if key.is_empty() {
        return Err(err("empty key"));
    }
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("parsed table has v"),
        Err(_) => toml::Value::String(raw.trim().to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut cur = table;
    for part in &parts[..parts.len() - 1] {
        let entry = cur
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = entry
            .as_table_mut()
            .ok_or_else(|| err(&format!("`{part}` is not a table")))?;
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// A value out of its range: the key that sets it and why.
type Check = Result<(), (String, String)>;

fn bad(key: impl Into<String>, reason: String) -> Check {
    Err((key.into(), reason))
}

fn positive(key: &str, v: f64) -> Check {
    if !v.is_finite() || v <= 0.0 {
        return bad(key, format!("must be a finite number > 0, got {v}"));
    }
    Ok(())
}

fn non_negative(key: &str, v: f64) -> Check {
    if !v.is_finite() || v < 0.0 {
        return bad(key, format!("must be a finite number >= 0, got {v}"));
    }
    Ok(())
}

/// A start position and its rates (velocity, acceleration) within the
/// limits the arithmetic keeps far from overflow.
fn start(key: &str, pos: &[f64; 2], rates: &[&[f64; 2]]) -> Check {
    if pos.iter().any(|x| x.abs() > MAX_COORDINATE) {
        return bad(
            key,
            format!("position {pos:?} is beyond ±{MAX_COORDINATE:e} m"),
        );
    }
    if rates
        .iter()
        .any(|r| r.iter().any(|x| x.abs() > MAX_START_RATE))
    {
        return bad(
            key,
            format!("a velocity or acceleration component is beyond ±{MAX_START_RATE:e}"),
        );
    }
    Ok(())
}

impl TrackerCfg {
    fn validate(&self, steps: u64) -> Check {
        match self.delete_after {
            Some(0) => bad(
                "tracker.delete-after",
                "must be at least 1 step (unset: never delete)".into(),
            ),
            Some(d) if d > steps => bad(
                "tracker.delete-after",
                format!(
                    "{d} steps is longer than the run ({steps}): it would never delete; leave it unset"
                ),
            ),
            _ => Ok(()),
        }
    }
}

impl SensorCfg {
    fn validate(&self) -> Check {
        positive("sensor.eta-r", self.eta_r)?;
        positive("sensor.sigma-theta", self.sigma_theta)?;
        positive("sensor.r0", self.r0)?;
        if let Some(r) = self.max_range {
            positive("sensor.max-range", r)?;
        }
        let pd = self.detection_probability;
        if !(pd > 0.0 && pd <= 1.0) {
            return bad(
                "sensor.detection-probability",
                format!("must be above 0 and at most 1, got {pd}"),
            );
        }
        if let Some(h) = self.detection_half_range {
            positive("sensor.detection-half-range", h)?;
        }
        let c = self.clutter_per_scan;
        if !(c.is_finite() && (0.0..=MAX_CLUTTER).contains(&c)) {
            return bad(
                "sensor.clutter-per-scan",
                format!("must be from 0 to {MAX_CLUTTER} false detections per scan, got {c}"),
            );
        }
        if let Some(r) = self.clutter_radius {
            positive("sensor.clutter-radius", r)?;
        }
        if c > 0.0 {
            if self.association == Association::Known {
                return bad(
                    "sensor.clutter-per-scan",
                    "needs sensor.association = \"unknown\": a false detection has no target id"
                        .into(),
                );
            }
            if self.clutter_radius.or(self.max_range).is_none() {
                return bad(
                    "sensor.clutter-per-scan",
                    "needs sensor.clutter-radius or sensor.max-range: the area clutter falls in"
                        .into(),
                );
            }
        }
        Ok(())
    }
}

/// The most clutter `sensor.clutter-per-scan` may ask for: a scan carries
/// at most [`crate::config::MAX_TARGETS`] detections on the wire, and 12
/// expected false ones leave room for a few targets most of the time (the
/// rest are dropped and counted: docs/model.md, "Clutter").
pub const MAX_CLUTTER: f64 = 12.0;

/// Unknown association: the tracker's keys, and what it cannot do yet.
fn association_fits(l: &Launch) -> Check {
    let t = &l.tracker;
    if l.sensor.association == Association::Known {
        if t.sets_association_keys() {
            return bad(
                "tracker",
                "association, gate-probability and confirm-* apply only with sensor.association = \"unknown\""
                    .into(),
            );
        }
        return Ok(());
    }
    let p = t.gate_probability();
    if !(p > 0.0 && p < 1.0) {
        return bad(
            "tracker.gate-probability",
            format!("must be above 0 and below 1, got {p}"),
        );
    }
    if t.management.unwrap_or_default() == Management::Score
        && (t.confirm_hits.is_some() || t.confirm_steps.is_some())
    {
        return bad(
            "tracker.confirm-hits",
            "confirm-hits and confirm-steps need tracker.management = \"m-of-n\" (the default, \"score\", confirms by the track's score)".into(),
        );
    }
    let (hits, of) = t.confirm();
    if of == 0 || of > l.steps {
        return bad(
            "tracker.confirm-steps",
            format!("must be from 1 to the run's {} steps, got {of}", l.steps),
        );
    }
    if hits == 0 || hits > of {
        return bad(
            "tracker.confirm-hits",
            format!("must be from 1 to confirm-steps ({of}), got {hits}"),
        );
    }
    if t.delete_after.is_none() {
        return bad(
            "tracker.delete-after",
            "sensor.association = \"unknown\" needs it: a confirmed track of clutter would never end"
                .into(),
        );
    }
    Ok(())
}

impl UavCfg {
    fn validate(&self) -> Check {
        positive("uav.v-max", self.v_max)?;
        positive("uav.a-max", self.a_max)?;
        non_negative("uav.d-safe", self.d_safe)?;
        positive("uav.r-comm", self.r_comm)?;
        if let Some(r) = self.r_beacon {
            positive("uav.r-beacon", r)?;
            if r < self.r_comm {
                return bad(
                    "uav.r-beacon",
                    format!(
                        "must be at least uav.r-comm ({}), got {r}: a link needs the peer's beacon",
                        self.r_comm
                    ),
                );
            }
        }
        non_negative("uav.battery", self.battery)?;
        non_negative("uav.pacing", self.pacing)?;
        if self.pacing > 1.0 {
            return bad(
                "uav.pacing",
                format!("must be in [0, 1], got {}", self.pacing),
            );
        }
        Ok(())
    }
}

impl ControllerCfg {
    fn validate(&self) -> Check {
        for (k, v) in [
            ("controller.k-centroid", self.k_centroid),
            ("controller.k-velocity", self.k_velocity),
            ("controller.k-link", self.k_link),
            ("controller.link-distance", self.link_distance),
            ("controller.k-unlink", self.k_unlink),
            ("controller.spread-distance", self.spread_distance),
            ("controller.k-collision", self.k_collision),
        ] {
            non_negative(k, v)?;
        }
        Ok(())
    }
}

impl PlannerCfg {
    /// The section's own ranges (what depends on the swarm or the pacing
    /// is checked across sections: `solver_fits`, `deadline_fits`).
    fn validate(&self) -> Check {
        if !(self.p.is_finite() && (0.0..=1.0).contains(&self.p)) {
            return bad("planner.p", format!("must lie in [0, 1], got {}", self.p));
        }
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return bad(
                "planner.horizon",
                format!("must be from 1 to {MAX_HORIZON}, got {}", self.horizon),
            );
        }
        non_negative("planner.link-cost", self.link_cost)?;
        if let Some(phi) = self.link_cost_per_m {
            non_negative("planner.link-cost-per-m", phi)?;
        }
        non_negative("planner.max-offset", self.max_offset)?;
        self.dp.validate()?;
        self.pso.validate()
    }
}

/// A count that bounds one factor of a decision's work: from 1 to `max`.
fn count(key: &str, v: usize, max: usize) -> Check {
    if v == 0 || v > max {
        return bad(key, format!("must be from 1 to {max}, got {v}"));
    }
    Ok(())
}

impl DpCfg {
    fn validate(&self) -> Check {
        count("planner.dp.beam-width", self.beam_width, MAX_BEAM_WIDTH)?;
        count(
            "planner.dp.centroid-rounds",
            self.centroid_rounds,
            MAX_CENTROID_ROUNDS,
        )?;
        // planner.dp.beam-rule: a name other than "spread" or "cheapest"
        // fails the parse, naming the key; either rule is valid at every
        // width.
        positive("planner.dp.centroid-step", self.centroid_step)
    }
}

impl PsoCfg {
    fn validate(&self) -> Check {
        count("planner.pso.particles", self.particles, MAX_PSO_PARTICLES)?;
        count(
            "planner.pso.iterations",
            self.iterations,
            MAX_PSO_ITERATIONS,
        )?;
        for (k, v) in [
            ("planner.pso.inertia", self.inertia),
            ("planner.pso.c1", self.c1),
            ("planner.pso.c2", self.c2),
        ] {
            non_negative(k, v)?;
        }
        positive("planner.pso.vmax", self.vmax)?;
        positive("planner.pso.vmax-binary", self.vmax_binary)
    }
}

impl FilterCfg {
    fn validate(&self) -> Check {
        positive("filter.init-velocity-sd", self.init_velocity_sd)?;
        positive("filter.init-acceleration-sd", self.init_acceleration_sd)
    }
}

impl ProtocolCfg {
    /// With the step's `dt`, which a paced step must fit in.
    fn validate(&self, dt: f64) -> Check {
        for (k, v) in [
            ("protocol.peer-timeout-ms", self.peer_timeout_ms),
            ("protocol.step-timeout-ms", self.step_timeout_ms),
            ("protocol.startup-timeout-ms", self.startup_timeout_ms),
        ] {
            if v == 0 || v > MAX_TIMEOUT_MS {
                return bad(
                    k,
                    format!("must be from 1 to {MAX_TIMEOUT_MS} (one hour), got {v}"),
                );
            }
        }
        // Agents give target-sim twice the step timeout, and target-sim may
        // spend one of them on a silent agent: a paced step must fit in the
        // other.
        if self.pacing == Pacing::Realtime && dt * 1000.0 >= self.step_timeout_ms as f64 {
            return bad(
                "protocol.pacing",
                format!(
                    "\"realtime\" paces one step per dt = {dt} s of wall time, which must be below \
                     protocol.step-timeout-ms ({} ms)",
                    self.step_timeout_ms
                ),
            );
        }
        Ok(())
    }
}

impl ClusteringCfg {
    fn validate(&self) -> Check {
        let r = self.threshold;
        if !(r.is_finite() && r > 0.0) {
            return bad(
                "clustering.threshold",
                format!("must be a finite number > 0 (a Bhattacharyya distance), got {r}"),
            );
        }
        Ok(())
    }
}

/// `[[uavs]]`: at least one, at most [`MAX_AGENTS`], ids 0..n in order,
/// finite starts within the limits.
fn uavs(l: &Launch) -> Check {
    let n = l.uavs.len();
    if n == 0 {
        return bad("uavs", "at least one [[uavs]] entry is required".into());
    }
    if n > MAX_AGENTS {
        return bad(
            "uavs",
            format!("{n} UAVs; at most {MAX_AGENTS} are supported"),
        );
    }
    for (i, u) in l.uavs.iter().enumerate() {
        if u.id as usize != i {
            return bad(
                format!("uavs[{i}].id"),
                format!(
                    "ids must be 0, 1, …, {} in order, got {}",
                    n.saturating_sub(1),
                    u.id
                ),
            );
        }
        for (j, v) in u.position.iter().chain(u.velocity.iter()).enumerate() {
            if !v.is_finite() {
                return bad(format!("uavs[{i}]"), format!("component {j} is not finite"));
            }
        }
        start(&format!("uavs[{i}]"), &u.position, &[&u.velocity])?;
    }
    Ok(())
}

/// `[[targets]]`: at least one, at most [`MAX_TARGETS`] and no more than
/// UAVs, ids unique and 0..m in order, finite starts within the limits;
/// `[clustering]`, which groups them, between the counts and the ids as
/// the checks have always run.
fn targets(l: &Launch) -> Check {
    let (n, m) = (l.uavs.len(), l.targets.len());
    if m == 0 {
        return bad(
            "targets",
            "at least one [[targets]] entry is required".into(),
        );
    }
    if m > MAX_TARGETS {
        return bad(
            "targets",
            format!("{m} targets; at most {MAX_TARGETS} are supported"),
        );
    }
    for (i, t) in l.targets.iter().enumerate() {
        if let Some(h) = l.targets[..i].iter().position(|u| u.id == t.id) {
            return bad(
                format!("targets[{i}].id"),
                format!("duplicate target id {} (targets[{h}] has it)", t.id),
            );
        }
    }
    if m > n {
        // The paper's swarm splits into groups, one or more UAVs per
        // cluster (II-B); with fewer UAVs than targets some target could
        // never be followed once they part.
        return bad(
            "targets",
            format!(
                "{m} targets but {n} UAVs: multi-target tracking (paper II-B) needs at least as many UAVs as targets"
            ),
        );
    }
    l.clustering.validate()?;
    l.tracker.validate(l.steps)?;
    association_fits(l)?;
    for (i, t) in l.targets.iter().enumerate() {
        if t.id as usize != i {
            return bad(
                format!("targets[{i}].id"),
                format!(
                    "ids must be 0, 1, …, {} in order, got {}",
                    m.saturating_sub(1),
                    t.id
                ),
            );
        }
        let all = t.position.iter().chain(&t.velocity).chain(&t.acceleration);
        if all.clone().any(|v| !v.is_finite()) {
            return bad(format!("targets[{i}]"), "a component is not finite".into());
        }
        start(
            &format!("targets[{i}]"),
            &t.position,
            &[&t.velocity, &t.acceleration],
        )?;
        let appear = t.appear.unwrap_or(0);
        if appear >= l.steps {
            return bad(
                format!("targets[{i}].appear"),
                format!(
                    "step {appear} is not one of the run's (0 to {}): the target would never appear",
                    l.steps.saturating_sub(1)
                ),
            );
        }
        if let Some(v) = t.vanish
            && v <= appear
        {
            return bad(
                format!("targets[{i}].vanish"),
                format!("step {v} is not after the target appears (step {appear})"),
            );
        }
    }
    Ok(())
}

/// What one section allows only given another: the exhaustive solver
/// given the swarm and the horizon.
fn solver_fits(l: &Launch) -> Check {
    let p = &l.planner;
    let peers = l.uavs.len().saturating_sub(1);
    if p.solver == Solver::Exhaustive && !crate::planner::exhaustive::feasible(peers, p.horizon) {
        return bad(
            "planner.solver",
            format!(
                "exhaustive enumerates 2^(peers·H) link sequences: {peers} peers × H = {} is {} bits, \
                 more than {}; use dp or pso, or fewer UAVs or a shorter horizon",
                p.horizon,
                peers * p.horizon,
                crate::planner::exhaustive::MAX_BITS
            ),
        );
    }
    Ok(())
}

/// A wall-clock deadline given the pacing and the step.
fn deadline_fits(l: &Launch) -> Check {
    let Some(ms) = l.planner.deadline_ms else {
        return Ok(());
    };
    if l.protocol.pacing != Pacing::Realtime {
        return bad(
            "planner.deadline-ms",
            "a wall-clock deadline needs protocol.pacing = \"realtime\" (`colro run \
             --realtime`): a lockstep run is bounded by evaluation budgets, which keeps it \
             deterministic"
                .into(),
        );
    }
    if !(ms.is_finite() && ms > 0.0 && ms < l.dt * 1000.0) {
        return bad(
            "planner.deadline-ms",
            format!(
                "must lie in (0, dt) = (0, {} ms), got {ms}: a decision must leave the step \
                 time to fly and report",
                l.dt * 1000.0
            ),
        );
    }
    Ok(())
}

/// Each section, then what spans sections, in one order (the first value
/// out of range is the one reported); then the typed models built from
/// them.
fn validate(file: &str, launch: Launch) -> Result<Settings, ConfigError> {
    let l = &launch;
    let checks = || -> Check {
        if l.steps == 0 || l.steps > MAX_STEPS {
            return bad(
                "steps",
                format!("must be from 1 to {MAX_STEPS}, got {}", l.steps),
            );
        }
        positive("dt", l.dt)?;
        non_negative("target-model.q", l.target_model.q)?;
        l.sensor.validate()?;
        l.uav.validate()?;
        l.controller.validate()?;
        l.planner.validate()?;
        solver_fits(l)?;
        l.filter.validate()?;
        l.protocol.validate(l.dt)?;
        deadline_fits(l)?;
        uavs(l)?;
        targets(l)
    };
    checks().map_err(|(key, reason)| ConfigError::Invalid {
        file: file.into(),
        key,
        reason,
        at: None,
    })?;
    let n = l.uavs.len();
    let motion = match l.target_model.kind {
        ModelKind::Ca => Motion::Ca(ConstantAcceleration {
            q: l.target_model.q,
        }),
        ModelKind::Cv => Motion::Cv(ConstantVelocity {
            q: l.target_model.q,
        }),
    };
    let sensor = SensorModel {
        eta_r: l.sensor.eta_r,
        sigma_theta: l.sensor.sigma_theta,
        r0: l.sensor.r0,
        max_range: l.sensor.max_range,
        fusion_r: l.sensor.fusion_r,
        detection_probability: l.sensor.detection_probability,
        detection_half_range: l.sensor.detection_half_range,
    };
    let network = crate::network::Network::from_cfg(file, &l.network, n, l.dt)?;
    let fusion = crate::fusion::Fusion::from_cfg(file, &l.fusion, || {
        crate::fusion::track_floor(&motion, &sensor, &l.filter, n, l.steps, l.dt)
    })?;
    Ok(Settings {
        launch,
        motion,
        sensor,
        network,
        fusion,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Serialize;

    /// A mode or solver has one name: in launch files and summaries
    /// (serde), on the command line (clap) and in tables (`as_str`).
    #[cfg(feature = "clap")]
    #[test]
    fn modes_and_solvers_have_one_name_everywhere() {
        use clap::ValueEnum;
        fn check<T: ValueEnum + Serialize + std::fmt::Display>(name: fn(&T) -> &'static str) {
            for v in T::value_variants() {
                let clap_name = v.to_possible_value().unwrap().get_name().to_string();
                assert_eq!(clap_name, name(v));
                assert_eq!(serde_json::to_value(v).unwrap(), name(v));
                assert_eq!(v.to_string(), name(v));
            }
        }
        check::<Mode>(|m| m.as_str());
        check::<Solver>(|s| s.as_str());
        assert_eq!(Mode::value_variants().len(), 3);
        assert_eq!(Solver::value_variants().len(), 4);
        // A name clap does not know is refused with the ones it does.
        let e = Solver::from_str("bogus", false).unwrap_err();
        assert!(e.contains("bogus"), "{e}");
    }

    const MINIMAL: &str = r#"
        [[targets]]
        id = 0
        position = [0.0, 0.0]
        velocity = [10.0, 0.0]
        [[uavs]]
        id = 0
        position = [-100.0, 0.0]
    "#;

    #[test]
    fn rollout_safety_reads_its_two_values_and_names_the_key_otherwise() {
        let read = |sets: &[&str]| {
            parse(
                "t.toml",
                MINIMAL,
                &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
            )
            .map(|s| s.launch.planner.rollout_safety)
        };
        assert_eq!(read(&[]).unwrap(), RolloutSafety::AsFlown);
        let off = read(&["planner.rollout-safety=\"off\""]).unwrap();
        assert_eq!(off, RolloutSafety::Off);
        let e = read(&["planner.rollout-safety=\"barrier\""]).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("planner.rollout-safety") && text.contains("as-flown"),
            "{text}"
        );
    }

    #[test]
    fn a_decision_deadline_needs_realtime_pacing_and_room_in_the_step() {
        let key = |sets: &[&str]| match parse(
            "t.toml",
            MINIMAL,
            &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        ) {
            Err(ConfigError::Invalid { key, .. }) => Some(key),
            Err(e) => panic!("{e}"),
            Ok(_) => None,
        };
        // Lockstep (the default): refused, the run must stay deterministic.
        assert_eq!(
            key(&["planner.deadline-ms=5"]).as_deref(),
            Some("planner.deadline-ms")
        );
        let rt = "protocol.pacing=\"realtime\"";
        // dt = 1 s: the budget must lie in (0, 1000) ms.
        assert_eq!(key(&[rt, "planner.deadline-ms=5"]), None);
        for bad in ["0", "-1", "1000", "inf"] {
            let set = format!("planner.deadline-ms={bad}");
            assert_eq!(
                key(&[rt, &set]).as_deref(),
                Some("planner.deadline-ms"),
                "{bad}"
            );
        }
    }

    #[test]
    fn minimal_file_gets_defaults() {
        let s = parse("t.toml", MINIMAL, &[]).unwrap();
        assert_eq!(s.launch.steps, 150);
        assert_eq!(s.launch.planner.horizon, 6);
        assert_eq!(s.n(), 1);
    }

    #[test]
    fn unknown_key_is_named() {
        let e = parse("t.toml", &format!("bogus = 1\n{MINIMAL}"), &[]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("t.toml") && msg.contains("bogus"), "{msg}");
    }

    #[test]
    fn override_sets_nested_keys_and_is_validated() {
        let s = parse("t.toml", MINIMAL, &["planner.p=0.01".into()]).unwrap();
        assert_eq!(s.launch.planner.p, 0.01);
        let e = parse("t.toml", MINIMAL, &["planner.p=1.5".into()]).unwrap_err();
        assert!(e.to_string().contains("planner.p"), "{e}");
        let e = parse("t.toml", MINIMAL, &["planner.nope=1".into()]).unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
    }

    #[test]
    fn out_of_range_values_are_rejected() {
        for (set, key) in [
            ("dt=0", "dt"),
            ("dt=-1.0", "dt"),
            ("planner.horizon=0", "planner.horizon"),
            ("sensor.eta-r=-0.1", "sensor.eta-r"),
            ("sensor.r0=nan", "sensor.r0"),
            // Finite but overflowing.
            ("steps=10000001", "steps"),
            (
                "protocol.step-timeout-ms=9223372036854775807",
                "protocol.step-timeout-ms",
            ),
            (
                "protocol.peer-timeout-ms=3600001",
                "protocol.peer-timeout-ms",
            ),
            ("planner.pso.particles=1000000000", "planner.pso.particles"),
            ("planner.pso.iterations=10001", "planner.pso.iterations"),
            (
                "planner.dp.centroid-rounds=1000000000000",
                "planner.dp.centroid-rounds",
            ),
            ("planner.dp.beam-width=1001", "planner.dp.beam-width"),
            ("planner.dp.centroid-step=0", "planner.dp.centroid-step"),
            ("planner.pso.c2=-0.5", "planner.pso.c2"),
            ("uav.r-beacon=inf", "uav.r-beacon"),
            // Below r-comm (2,000 m by default): a link needs the beacon.
            ("uav.r-beacon=1999.9", "uav.r-beacon"),
        ] {
            let e = parse("t.toml", MINIMAL, &[set.into()]).unwrap_err();
            assert!(e.to_string().contains(key), "{set}: {e}");
        }
    }

    #[test]
    fn a_detection_probability_outside_0_to_1_is_refused_at_its_line() {
        // MINIMAL's eight lines, then [sensor] at 9 and the key at 10.
        let with = |v: &str| format!("{MINIMAL}[sensor]\ndetection-probability = {v}\n");
        for v in ["0.0", "-0.1", "1.5", "nan"] {
            let e = parse("t.toml", &with(v), &[]).unwrap_err().to_string();
            assert!(
                e.contains("t.toml:10:")
                    && e.contains("sensor.detection-probability")
                    && e.contains("must be above 0 and at most 1"),
                "{v}: {e}"
            );
        }
        for v in ["1.0", "0.25"] {
            assert!(parse("t.toml", &with(v), &[]).is_ok(), "{v}");
        }
        let e = parse("t.toml", MINIMAL, &["sensor.detection-half-range=0".into()]).unwrap_err();
        assert!(e.to_string().contains("sensor.detection-half-range"), "{e}");
    }

    #[test]
    fn a_sensor_that_always_detects_leaves_the_resolved_file_as_it_was() {
        // The two keys at their defaults are not written (study files keep
        // their bytes); set, they are.
        let plain = parse("t.toml", MINIMAL, &[]).unwrap().to_toml();
        assert!(!plain.contains("detection"), "{plain}");
        let set = parse(
            "t.toml",
            MINIMAL,
            &["sensor.detection-probability=0.9".into()],
        )
        .unwrap();
        assert!(set.to_toml().contains("detection-probability = 0.9"));
    }

    #[test]
    fn clutter_and_unknown_association_are_refused_at_their_key_when_wrong() {
        let try_ = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            parse("t.toml", MINIMAL, &sets)
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        let unknown = ["sensor.association=\"unknown\"", "tracker.delete-after=3"];
        assert!(try_(&unknown).is_ok());
        for (extra, key, why) in [
            (
                vec!["sensor.clutter-per-scan=-1"],
                "sensor.clutter-per-scan",
                "from 0",
            ),
            (
                vec!["sensor.clutter-per-scan=13"],
                "sensor.clutter-per-scan",
                "from 0",
            ),
            (
                vec!["sensor.clutter-per-scan=nan"],
                "sensor.clutter-per-scan",
                "from 0",
            ),
            (
                vec!["sensor.clutter-per-scan=2"],
                "sensor.clutter-per-scan",
                "clutter-radius",
            ),
            (vec!["sensor.clutter-radius=0"], "sensor.clutter-radius", ""),
            (
                vec!["tracker.gate-probability=1"],
                "tracker.gate-probability",
                "below 1",
            ),
            (
                vec!["tracker.gate-probability=0"],
                "tracker.gate-probability",
                "above 0",
            ),
            (
                vec!["tracker.management=\"m-of-n\"", "tracker.confirm-hits=4"],
                "tracker.confirm-hits",
                "confirm-steps (3)",
            ),
            (
                vec!["tracker.management=\"m-of-n\"", "tracker.confirm-hits=0"],
                "tracker.confirm-hits",
                "from 1",
            ),
            (
                vec!["tracker.management=\"m-of-n\"", "tracker.confirm-steps=0"],
                "tracker.confirm-steps",
                "from 1",
            ),
        ] {
            let mut sets = unknown.to_vec();
            sets.extend(extra.iter().copied());
            let e = try_(&sets).unwrap_err();
            assert!(e.contains(key) && e.contains(why), "{extra:?}: {e}");
        }
        // Unknown association needs delete-after; clutter needs unknown
        // association; the tracker's keys need it too.
        let e = try_(&["sensor.association=\"unknown\""]).unwrap_err();
        assert!(e.contains("tracker.delete-after"), "{e}");
        let e = try_(&["sensor.max-range=500", "sensor.clutter-per-scan=1"]).unwrap_err();
        assert!(
            e.contains("sensor.clutter-per-scan") && e.contains("unknown"),
            "{e}"
        );
        let e = try_(&["tracker.association=\"jpda\""]).unwrap_err();
        assert!(e.contains("tracker") && e.contains("unknown"), "{e}");
        let e = try_(&["sensor.association=\"guess\""]).unwrap_err();
        assert!(e.contains("association"), "{e}");
        // At their defaults none is written: a file without them reads and
        // writes as before.
        let plain = parse("t.toml", MINIMAL, &[]).unwrap().to_toml();
        assert!(
            !plain.contains("clutter") && !plain.contains("association"),
            "{plain}"
        );
    }

    #[test]
    fn a_saved_file_of_an_older_colro_opens_with_its_planner_keys_moved() {
        // The flat keys an older colro wrote, read at their new places.
        let old = format!(
            "{MINIMAL}[planner]\nbeam-width = 5\npso-particles = 12\npso-warm-start = false\n"
        );
        let s = parse_saved("launch.toml", &old).unwrap();
        let p = &s.launch.planner;
        assert_eq!(
            (p.dp.beam_width, p.pso.particles, p.pso.warm_start),
            (5, 12, false)
        );
        // A file of today's keys reads as parse reads it.
        let now = parse("t.toml", MINIMAL, &[]).unwrap();
        assert_eq!(
            parse_saved("t.toml", &now.to_toml()).unwrap().launch,
            now.launch
        );
        // A launch file a user writes still gets the error naming the new key.
        assert!(parse("t.toml", &old, &[]).is_err());
    }

    #[test]
    fn a_target_must_appear_within_the_run_and_vanish_after_it_appears() {
        // MINIMAL's target is [[targets]] at line 2; its run has 10 steps
        // (--set steps=10): it may appear at 0 to 9 and vanish after that.
        let with = |sets: &[&str]| {
            let mut all = vec!["steps=10".to_string()];
            all.extend(sets.iter().map(|s| s.to_string()));
            parse("t.toml", MINIMAL, &all)
        };
        let set = |key: &str, v: u64| {
            format!(
                "targets=[{{ id = 0, position = [0.0, 0.0], velocity = [1.0, 0.0], {key} = {v} }}]"
            )
        };
        for (sets, key, why) in [
            (
                vec![set("appear", 10)],
                "targets[0].appear",
                "step 10 is not one of the run's (0 to 9)",
            ),
            (
                vec![set("vanish", 0)],
                "targets[0].vanish",
                "step 0 is not after the target appears (step 0)",
            ),
        ] {
            let refs: Vec<&str> = sets.iter().map(String::as_str).collect();
            let e = with(&refs).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains(why), "{e}");
        }
        let ok = "targets=[{ id = 0, position = [0.0, 0.0], velocity = [1.0, 0.0], appear = 9, vanish = 10 }]";
        let s = with(&[ok]).unwrap();
        let t = &s.launch.targets[0];
        assert!(!t.alive(8) && t.alive(9) && !t.alive(10));
    }

    #[test]
    fn delete_after_is_at_least_one_step_and_within_the_run() {
        let with = |v: &str| {
            parse(
                "t.toml",
                MINIMAL,
                &["steps=10".into(), format!("tracker.delete-after={v}")],
            )
        };
        for (v, why) in [
            ("0", "must be at least 1 step"),
            ("11", "longer than the run (10)"),
        ] {
            let e = with(v).unwrap_err().to_string();
            assert!(
                e.contains("tracker.delete-after") && e.contains(why),
                "{v}: {e}"
            );
        }
        assert_eq!(with("10").unwrap().launch.tracker.delete_after, Some(10));
        // Unset, the section is left out of the resolved file.
        assert!(
            !parse("t.toml", MINIMAL, &[])
                .unwrap()
                .to_toml()
                .contains("[tracker]")
        );
    }

    #[test]
    fn huge_start_coordinates_are_refused() {
        // Finite but huge: dp's arithmetic squares them.
        for (text, key) in [
            (
                MINIMAL.replace("[-100.0, 0.0]", "[1e100, 1e100]"),
                "uavs[0]",
            ),
            (
                MINIMAL.replace("[0.0, 0.0]", "[0.0, 1.0000001e7]"),
                "targets[0]",
            ),
            (
                MINIMAL.replace("[10.0, 0.0]", "[10001.0, 0.0]"),
                "targets[0]",
            ),
        ] {
            let e = parse("t.toml", &text, &[]).unwrap_err();
            assert!(e.to_string().contains(key), "{e}");
        }
        // The bounds themselves are allowed.
        let edge = MINIMAL.replace("[-100.0, 0.0]", "[-1e7, 1e7]");
        assert!(parse("t.toml", &edge, &[]).is_ok());
    }

    #[test]
    fn a_launch_file_s_errors_point_at_their_line_and_column() {
        // Counted by hand: line 2 of "a = 1\nbé = [2\n" is `bé = [2`, and
        // its `[`, byte 12, is the sixth character (é is two bytes, one
        // character).
        assert_eq!(
            Place::of("a = 1\nbé = [2\n", 12),
            Place { line: 2, column: 6 }
        );
        assert_eq!(Place::of("a = 1\n", 0), Place { line: 1, column: 1 });
        // MINIMAL's lines: 1 is empty, 2–5 the target, 6–8 the UAV; the
        // planner table follows at 9 and its key at 10, indented 8 spaces.
        let with = |line: &str| format!("{MINIMAL}        [planner]\n        {line}\n");
        // A mistyped key in the file: its line, column 9, and the guess.
        let e = parse("t.toml", &with("horizn = 6"), &[]).unwrap_err();
        match &e {
            ConfigError::Syntax {
                file,
                line,
                column,
                message,
            } => {
                assert_eq!((file.as_str(), *line, *column), ("t.toml", 10, 9));
                assert!(
                    message.starts_with(
                        "unknown key `planner.horizn`; did you mean `planner.horizon`?"
                    ),
                    "{message}"
                );
                assert!(!message.contains('\n'), "{message}");
            }
            other => panic!("{other:?}"),
        }
        assert!(
            e.to_string()
                .starts_with("t.toml:10:9: unknown key `planner.horizn`"),
            "{e}"
        );
        // A value of the wrong type: its key, at the value.
        let e = parse("t.toml", &with("horizon = \"six\""), &[]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("t.toml:10:19: key `planner.horizon`: invalid type"),
            "{e}"
        );
        // A value out of range in the file: at the value, column 13.
        let e = parse("t.toml", &with("p = 1.5"), &[]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("t.toml:10:13: key `planner.p`: must lie in [0, 1]"),
            "{e}"
        );
        // The same value from --set is the --set's: no place in the file.
        let e = parse("t.toml", &with("horizon = 6"), &["planner.p=1.5".into()]).unwrap_err();
        assert!(e.to_string().starts_with("t.toml: key `planner.p`:"), "{e}");
        // An entry of an array of tables: its header, `[[uavs]]` at line 6.
        let far = MINIMAL.replace("[-100.0, 0.0]", "[1e9, 0.0]");
        let e = parse("t.toml", &far, &[]).unwrap_err();
        assert!(
            e.to_string().starts_with("t.toml:6:9: key `uavs[0]`:"),
            "{e}"
        );
        // Not TOML: where the parser stopped, the message on one line.
        let e = parse("t.toml", "steps = 10\nseed = [1\n", &[]).unwrap_err();
        assert!(
            e.to_string().starts_with("t.toml:2:10: unclosed array"),
            "{e}"
        );
        // A --set written as two arguments names the form it takes.
        let e = parse("t.toml", MINIMAL, &["steps".into()]).unwrap_err();
        assert!(e.to_string().contains("`--set steps=VALUE`"), "{e}");
        // A mistyped --set: one line, with the guess.
        let e = parse("t.toml", MINIMAL, &["planner.pp=0.1".into()]).unwrap_err();
        assert!(!e.to_string().contains('\n'), "{e}");
        assert!(
            e.to_string()
                .contains("unknown key `planner.pp`; did you mean `planner.p`?"),
            "{e}"
        );
    }

    #[test]
    fn a_mistyped_set_is_blamed_with_a_suggestion() {
        // The file is fine; the --set is not.
        let e = parse("t.toml", MINIMAL, &["planner.pp=0.1".into()]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("--set planner.pp=0.1"), "{msg}");
        assert!(msg.contains("did you mean `planner.p`?"), "{msg}");
        let e = parse("t.toml", MINIMAL, &["stpes=10".into()]).unwrap_err();
        assert!(e.to_string().contains("did you mean `steps`?"), "{e}");
        // Far from any key: no guess.
        let e = parse("t.toml", MINIMAL, &["planner.zzzzzz=1".into()]).unwrap_err();
        assert!(!e.to_string().contains("did you mean"), "{e}");
        // A broken file is still the file's, --set or not.
        let bad = format!("bogus = 1\n{MINIMAL}");
        let e = parse("t.toml", &bad, &["steps=10".into()]).unwrap_err();
        assert!(
            e.to_string().contains("t.toml") && e.to_string().contains("bogus"),
            "{e}"
        );
    }

    #[test]
    fn the_planner_sections_are_read_from_their_tables_and_from_dotted_sets() {
        let text = format!(
            "{MINIMAL}        [planner.dp]\n        beam-width = 4\n        beam-rule = \"spread\"\n\
             [planner.pso]\n        particles = 12\n        warm-start = false\n"
        );
        let sets = [
            "planner.pso.particles=40".into(),
            "planner.dp.centroid-step=20".into(),
        ];
        let s = parse("t.toml", &text, &sets).unwrap();
        let p = &s.launch.planner;
        assert_eq!(
            p.dp,
            DpCfg {
                beam_width: 4,
                beam_rule: BeamRule::Spread,
                centroid_rounds: 6,
                centroid_step: 20.0,
            }
        );
        assert_eq!((p.pso.particles, p.pso.iterations), (40, 50));
        assert!(!p.pso.warm_start);
        // A key of one section in the other is unknown there.
        let e = parse("t.toml", MINIMAL, &["planner.pso.beam-width=4".into()]).unwrap_err();
        assert!(
            e.to_string()
                .contains("unknown key `planner.pso.beam-width`"),
            "{e}"
        );
        // A value out of range in a section's table: at the value (line 11
        // of MINIMAL with `[planner.pso]` at 9 and `inertia` at 10, column
        // 19 after 8 spaces and `inertia = `).
        let bad = format!("{MINIMAL}        [planner.pso]\n        inertia = -1.0\n");
        let e = parse("t.toml", &bad, &[]).unwrap_err();
        assert!(
            e.to_string().starts_with(
                "t.toml:10:19: key `planner.pso.inertia`: must be a finite number >= 0"
            ),
            "{e}"
        );
    }

    /// Every key that moved, written as a `--set`, and the error it gets:
    /// both written out here by hand.
    #[test]
    fn each_moved_key_names_its_new_one() {
        for (set, message) in [
            (
                "planner.beam-width=8",
                "--set planner.beam-width=8: `planner.beam-width` is now `planner.dp.beam-width` ([planner.dp] beam-width)",
            ),
            (
                "planner.beam-rule=\"spread\"",
                "--set planner.beam-rule=\"spread\": `planner.beam-rule` is now `planner.dp.beam-rule` ([planner.dp] beam-rule)",
            ),
            (
                "planner.centroid-rounds=6",
                "--set planner.centroid-rounds=6: `planner.centroid-rounds` is now `planner.dp.centroid-rounds` ([planner.dp] centroid-rounds)",
            ),
            (
                "planner.centroid-step=40",
                "--set planner.centroid-step=40: `planner.centroid-step` is now `planner.dp.centroid-step` ([planner.dp] centroid-step)",
            ),
            (
                "planner.pso-particles=30",
                "--set planner.pso-particles=30: `planner.pso-particles` is now `planner.pso.particles` ([planner.pso] particles)",
            ),
            (
                "planner.pso-iterations=50",
                "--set planner.pso-iterations=50: `planner.pso-iterations` is now `planner.pso.iterations` ([planner.pso] iterations)",
            ),
            (
                "planner.pso-inertia=0.7",
                "--set planner.pso-inertia=0.7: `planner.pso-inertia` is now `planner.pso.inertia` ([planner.pso] inertia)",
            ),
            (
                "planner.pso-c1=1.5",
                "--set planner.pso-c1=1.5: `planner.pso-c1` is now `planner.pso.c1` ([planner.pso] c1)",
            ),
            (
                "planner.pso-c2=1.5",
                "--set planner.pso-c2=1.5: `planner.pso-c2` is now `planner.pso.c2` ([planner.pso] c2)",
            ),
            (
                "planner.pso-vmax=75",
                "--set planner.pso-vmax=75: `planner.pso-vmax` is now `planner.pso.vmax` ([planner.pso] vmax)",
            ),
            (
                "planner.pso-vmax-binary=4",
                "--set planner.pso-vmax-binary=4: `planner.pso-vmax-binary` is now `planner.pso.vmax-binary` ([planner.pso] vmax-binary)",
            ),
            (
                "planner.pso-warm-start=false",
                "--set planner.pso-warm-start=false: `planner.pso-warm-start` is now `planner.pso.warm-start` ([planner.pso] warm-start)",
            ),
        ] {
            let e = parse("t.toml", MINIMAL, &[set.into()]).unwrap_err();
            assert!(matches!(e, ConfigError::Override { .. }), "{set}: {e:?}");
            assert_eq!(e.to_string(), message);
        }
        // Twelve keys moved; each new one is a key of the resolved file.
        assert_eq!(MOVED_KEYS.len(), 12);
        let resolved: toml::Table =
            toml::from_str(&parse("t.toml", MINIMAL, &[]).unwrap().to_toml()).unwrap();
        for (_, new) in MOVED_KEYS {
            let mut parts = new.split('.');
            let mut v = resolved.get(parts.next().unwrap());
            for part in parts {
                v = v.and_then(|v| v.get(part));
            }
            assert!(v.is_some(), "{new} is not in the resolved file");
        }
    }

    #[test]
    fn a_moved_key_in_the_file_is_refused_at_its_place() {
        // In `[planner]` at line 10 (MINIMAL's 8 lines, then the table), the
        // key at column 9 after its indent.
        let text = format!("{MINIMAL}        [planner]\n        pso-particles = 30\n");
        let e = parse("t.toml", &text, &[]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.toml:10:9: `planner.pso-particles` is now `planner.pso.particles` ([planner.pso] particles)"
        );
        // As a dotted key at the top: line 1, column 9 (`planner.` before it).
        let text = format!("planner.beam-rule = \"spread\"\n{MINIMAL}");
        let e = parse("t.toml", &text, &[]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.toml:1:9: `planner.beam-rule` is now `planner.dp.beam-rule` ([planner.dp] beam-rule)"
        );
        // Of two, the first the file writes (line 11 before line 12),
        // whatever their order in the table of moved keys.
        let text = format!(
            "{MINIMAL}        [planner]\n        horizon = 6\n        pso-vmax = 75.0\n        beam-width = 8\n"
        );
        let e = parse("t.toml", &text, &[]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.toml:11:9: `planner.pso-vmax` is now `planner.pso.vmax` ([planner.pso] vmax)"
        );
        // The file's is reported before a --set's, and a --set that writes
        // the table whole is read too.
        let text = format!("planner.beam-rule = \"spread\"\n{MINIMAL}");
        let e = parse("t.toml", &text, &["planner.pso-c1=1".into()]).unwrap_err();
        assert!(e.to_string().starts_with("t.toml:1:9: "), "{e}");
        let e = parse(
            "t.toml",
            MINIMAL,
            &["planner={ centroid-step = 10 }".into()],
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "--set planner={ centroid-step = 10 }: `planner.centroid-step` is now `planner.dp.centroid-step` ([planner.dp] centroid-step)"
        );
    }

    #[test]
    fn a_deeply_nested_file_gets_a_short_error() {
        let text = format!("x = {}1{}", "[".repeat(50_000), "]".repeat(50_000));
        let e = parse("deep.toml", &text, &[]).unwrap_err();
        assert!(e.to_string().len() < 2200, "{} bytes", e.to_string().len());
        assert!(e.to_string().contains("deep.toml"));
    }

    #[test]
    fn resolved_toml_round_trips() {
        let s = parse("t.toml", MINIMAL, &[]).unwrap();
        let again = parse("resolved.toml", &s.to_toml(), &[]).unwrap();
        assert_eq!(s, again);
    }
}
