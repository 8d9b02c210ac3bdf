//! Sensing beyond the paper's ideal sensor (docs/model.md, "Missed
//! detections") over real processes and iceoryx2.

/// multi-5uav-3tgt with a detection probability of 0.7: the multi-process
/// traces are the in-process ones, and each agent fused its own fix of a
/// target at about 7 steps in 10 (every target is in range: the file sets
/// no sensing range).
#[test]
fn a_sensor_that_misses_gives_the_same_traces_in_and_out_of_process_at_its_rate() {
    let sets = [
        &[
            "--set",
            "steps=30",
            "--set",
            "sensor.detection-probability=0.7",
        ][..],
        &e2e::PATIENT,
    ]
    .concat();
    let launch = "launch/multi-5uav-3tgt.toml";
    let multi = e2e::run_launch(launch, "misses", &sets, false);
    let inproc = e2e::run_launch(
        launch,
        "misses-in",
        &[&sets[..], &["--in-process"]].concat(),
        false,
    );
    e2e::same_traces(&multi, &inproc, 5);
    for i in 0..5u32 {
        let trace = e2e::agent_trace(&multi, i as usize);
        let offered = trace.len() * 3;
        let own = trace
            .iter()
            .flat_map(|r| &r.fused)
            .filter(|f| f.sender == i)
            .count();
        // Binomial(offered, 0.7): within 4 standard deviations,
        // √(offered · 0.7 · 0.3), of 0.7 · offered.
        let (mean, sd) = (0.7 * offered as f64, (offered as f64 * 0.7 * 0.3).sqrt());
        assert_eq!(offered, 90, "agent {i}: 30 steps of 3 targets");
        assert!(
            (own as f64 - mean).abs() <= 4.0 * sd,
            "agent {i}: {own} own fixes of {offered}"
        );
    }
}
