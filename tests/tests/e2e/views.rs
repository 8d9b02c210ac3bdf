//! `colro inspect`, `colro plot`, `colro run --plot`, `colro sweep` and
//! `colro compare`, end to end on short in-process runs (20–30 steps): the
//! figures are real PNGs of the stated size with something drawn in them,
//! `inspect` shows what the traces hold, broken traces give errors that
//! name the file and line, the sweep writes one row per (p, seed), and
//! compare pairs two sweeps' runs. One run per test directory.

use std::collections::HashSet;
use std::fs;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use colro_core::trace::TimingRecord;
use e2e::{agent_trace, assert_ok, colro, fresh_dir, jsonl, truth_trace};
use serde_json::json;

const LAUNCH: &str = "launch/single-3uav.toml";
const STEPS: &str = "steps=30";

/// One short in-process run into `<fresh dir>/run`.
fn short_run(name: &str, extra: &[&str]) -> PathBuf {
    let out = fresh_dir(name).join("run");
    let mut args = vec![
        "run",
        LAUNCH,
        "--in-process",
        "--quiet",
        "--set",
        STEPS,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    assert_ok(&colro(&args));
    out
}

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A PNG of 1200×800 (read from the IHDR header, bytes 16..24) whose pixels
/// are not blank: many distinct colours and a fair share of non-white.
fn assert_figure(path: &Path) {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG",
        path.display()
    );
    assert_eq!(&bytes[12..16], b"IHDR", "{}", path.display());
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((w, h), (1200, 800), "{}: size", path.display());
    let mut reader = png::Decoder::new(Cursor::new(bytes))
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().expect("fits in memory")];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    let px: Vec<[u8; 3]> = buf[..info.buffer_size()]
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let colours: HashSet<[u8; 3]> = px.iter().copied().collect();
    // Anti-aliased text and lines in several colours give hundreds; a blank
    // or axes-only canvas gives a handful.
    assert!(
        colours.len() > 40,
        "{}: only {} distinct colours",
        path.display(),
        colours.len()
    );
    let inked = px.iter().filter(|p| **p != [255, 255, 255]).count();
    assert!(
        inked * 100 > px.len(),
        "{}: {inked} of {} pixels drawn",
        path.display(),
        px.len()
    );
}

#[test]
fn run_with_plot_writes_every_figure() {
    let run = short_run("plot-run", &["--plot"]);
    let figures = run.join("figures");
    for name in [
        "trajectories.png",
        "links.png",
        "error-target-0.png",
        "communication.png",
    ] {
        assert_figure(&figures.join(name));
    }
}

#[test]
fn plot_overlays_a_baseline_into_the_chosen_directory() {
    let ours = short_run("plot-ours", &[]);
    let base = short_run("plot-base", &["--mode", "centralized"]);
    let out = ours.parent().unwrap().join("figs");
    let o = colro(&[
        "plot",
        ours.to_str().unwrap(),
        "--baseline",
        base.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    for name in [
        "error-target-0.png",
        "communication.png",
        "trajectories.png",
    ] {
        assert_figure(&out.join(name));
        // The files written are listed.
        assert!(
            stdout(&o).contains(name),
            "{name} not listed:\n{}",
            stdout(&o)
        );
    }
    assert!(!ours.join("figures").exists(), "--out was not honoured");
}

#[test]
fn plot_of_a_monte_carlo_directory_draws_the_error_distribution() {
    let dir = fresh_dir("plot-mc");
    let mut csv = String::from(
        "solver,run,seed,mean_error_m,rmse_position_m,mean_trace_position_m2,link_duty,\
         messages_sent,energy_used,planner_median_us,planner_p99_us,evaluations_mean\n",
    );
    for r in 0..12u32 {
        for (solver, base) in [("dp", 3.0), ("pso", 4.5)] {
            let e = base + f64::from(r % 5) * 0.3 + f64::from(r) * 0.01;
            csv += &format!(
                "{solver},{r},{},{e},{},{},0.4,100,25,1500,3000,180\n",
                r + 1,
                e * 1.3,
                e * e
            );
        }
    }
    fs::write(dir.join("runs.csv"), csv).unwrap();
    assert_ok(&colro(&["plot", dir.to_str().unwrap()]));
    assert_figure(&dir.join("figures/mc-error.png"));
    // Without steps.csv (a study from before it existed) there is no
    // figure over time; with one, there is, listed.
    assert!(!dir.join("figures/mc-error-time.png").exists());
    let mut steps = String::from(
        "solver,k,runs,mean_error_m,sd_error_m,rms_error_m,mean_trace_position_m2,active_links\n",
    );
    for k in 0..40u32 {
        for (solver, late) in [("dp", 1.5), ("pso", 1.45)] {
            let e = late + 20.0 * (-f64::from(k) / 5.0).exp();
            let links = if k < 10 { 2.0 } else { late - 1.3 };
            steps += &format!("{solver},{k},12,{e},0.3,{},{},{links}\n", e * 1.2, e * e);
        }
    }
    fs::write(dir.join("steps.csv"), steps).unwrap();
    let o = colro(&["plot", dir.to_str().unwrap()]);
    assert_ok(&o);
    assert!(stdout(&o).contains("mc-error-time.png"), "{}", stdout(&o));
    assert_figure(&dir.join("figures/mc-error-time.png"));
    fs::remove_file(dir.join("steps.csv")).unwrap();

    // A broken line is named by file and line.
    let head = "solver,run,seed,mean_error_m,rmse_position_m,mean_trace_position_m2,link_duty,\
                messages_sent,energy_used,planner_median_us,planner_p99_us,evaluations_mean\n";
    fs::write(
        dir.join("runs.csv"),
        format!("{head}dp,0,1,3.5,4,9,0.4,100,25,1500,3000,180\ndp,1,2,oops,4,9,0.4,100,25,1500,3000,180\n"),
    )
    .unwrap();
    let o = colro(&["plot", dir.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("runs.csv:3: `mean_error_m` = `oops`"),
        "{}",
        stderr(&o)
    );
}

/// A study table read with the csv crate: its header, then each row's cells.
fn read_table(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| rec.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

/// How many pixels of the PNG at `path` are exactly `rgb`.
fn pixels_of(path: &Path, rgb: [u8; 3]) -> usize {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().expect("fits in memory")];
    let info = reader.next_frame(&mut buf).unwrap();
    buf[..info.buffer_size()]
        .chunks_exact(3)
        .filter(|c| *c == rgb)
        .count()
}

/// The multi-target figures (Figs. 7–12 of paper III-B): a short run of
/// the five-UAV, three-target scenario against its centralized baseline
/// gets them, besides the per-run figures; a single-target run does not.
#[test]
fn plot_of_a_multi_target_run_draws_the_assignment_figures() {
    let dir = fresh_dir("plot-multi");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "run",
            "launch/multi-5uav-3tgt.toml",
            "--in-process",
            "--quiet",
            "--set",
            STEPS,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        assert_ok(&colro(&args));
        out
    };
    let ours = run("colro", &[]);
    let base = run("central", &["--mode", "centralized"]);
    let figs = dir.join("figs");
    let o = colro(&[
        "plot",
        ours.to_str().unwrap(),
        "--baseline",
        base.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let multi = [
        "multi-trajectories.png",
        "multi-error-target-0.png",
        "multi-error-target-1.png",
        "multi-error-target-2.png",
        "multi-communication.png",
        "gospa.png",
    ];
    for name in multi
        .iter()
        .chain(&["trajectories.png", "communication.png"])
    {
        assert_figure(&figs.join(name));
        assert!(
            stdout(&o).contains(name),
            "{name} not listed:\n{}",
            stdout(&o)
        );
    }
    // One colour per target (the first three of the palette) on the map.
    let map = figs.join("multi-trajectories.png");
    for rgb in [[31, 119, 180], [255, 127, 14], [44, 160, 44]] {
        let n = pixels_of(&map, rgb);
        assert!(n > 200, "{}: colour {rgb:?} on {n} pixels", map.display());
    }
    // No target 3 in a three-target run. GOSPA's parts for several
    // targets, but no detections where every fix names its target.
    assert!(!figs.join("multi-error-target-3.png").exists());
    assert_figure(&figs.join("gospa-parts.png"));
    assert!(stdout(&o).contains("gospa-parts.png"), "{}", stdout(&o));
    assert!(!figs.join("detections.png").exists());

    // Without a baseline the figures are drawn all the same, less the
    // baseline's black reference curve.
    let alone = dir.join("alone");
    let o = colro(&[
        "plot",
        ours.to_str().unwrap(),
        "--out",
        alone.to_str().unwrap(),
    ]);
    assert_ok(&o);
    for name in multi {
        assert_figure(&alone.join(name));
    }
    for name in &multi[1..] {
        let (with, without) = (
            pixels_of(&figs.join(name), [0, 0, 0]),
            pixels_of(&alone.join(name), [0, 0, 0]),
        );
        assert!(
            with > without + 300,
            "{name}: {with} black pixels with the baseline, {without} without"
        );
    }

    // Without summary.json the cost per step comes from the traces'
    // energy_left: the same figure.
    fs::remove_file(ours.join("summary.json")).unwrap();
    let traces = dir.join("traces");
    assert_ok(&colro(&[
        "plot",
        ours.to_str().unwrap(),
        "--out",
        traces.to_str().unwrap(),
    ]));
    assert!(
        fs::read(traces.join("multi-communication.png")).unwrap()
            == fs::read(alone.join("multi-communication.png")).unwrap(),
        "the cost per step from the traces differs from summary.json's"
    );

    // A run with unknown association (clutter, missed detections) gets
    // the detections and GOSPA's parts besides the assignment's figures.
    let clutter = dir.join("clutter");
    assert_ok(&colro(&[
        "run",
        "launch/clutter-5uav-3tgt.toml",
        "--in-process",
        "--quiet",
        "--set",
        STEPS,
        "--out",
        clutter.to_str().unwrap(),
    ]));
    let o = colro(&["plot", clutter.to_str().unwrap()]);
    assert_ok(&o);
    for name in ["detections.png", "gospa-parts.png", "gospa.png"] {
        assert_figure(&clutter.join("figures").join(name));
        assert!(
            stdout(&o).contains(name),
            "{name} not listed:\n{}",
            stdout(&o)
        );
    }

    // A single-target run of known association gets its usual figures and
    // none of these (no gospa-parts.png, no detections.png).
    let single = short_run("plot-single", &[]);
    let out = single.parent().unwrap().join("figs");
    let o = colro(&[
        "plot",
        single.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    assert!(!stdout(&o).contains("multi-"), "{}", stdout(&o));
    let mut names: Vec<String> = fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "communication.png",
            "error-target-0.png",
            "links.png",
            "trajectories.png"
        ]
    );
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn inspect_shows_what_the_traces_hold() {
    let run = short_run("inspect", &[]);
    let dir = run.to_str().unwrap();
    let o = colro(&[
        "inspect", dir, "--agent", "1", "--steps", "10..13", "--json",
    ]);
    assert_ok(&o);
    // `colro inspect --json` prints the orchestrator's object, read as
    // JSON; the traces it is checked against are read as their records.
    let doc: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("inspect --json");
    let rows = doc["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "steps 10, 11, 12");
    let trace = agent_trace(&run, 1);
    let truth = truth_trace(&run);
    let timing: Vec<TimingRecord> = jsonl(&run.join("agent-1.timing.jsonl"));
    for row in rows {
        let k = row["k"].as_u64().unwrap();
        let rec = trace.iter().find(|r| r.k == k).unwrap();
        for c in 0..2 {
            assert!(close(row["position"][c].as_f64().unwrap(), rec.position[c]));
        }
        let cov = rec.targets[0].cov.as_ref().unwrap();
        let tr = cov[0] + cov[7];
        let t = &row["targets"][0];
        assert!(close(t["trace_p_m2"].as_f64().unwrap(), tr), "k {k}");
        let mean = rec.targets[0].mean.as_ref().unwrap();
        let x = truth.iter().find(|r| r.k == k).unwrap().targets[0].state;
        let err = (mean[0] - x[0]).hypot(mean[1] - x[1]);
        assert!(close(t["error_m"].as_f64().unwrap(), err), "k {k}");
        assert_eq!(row["links_active"], json!(rec.links_active));
        assert_eq!(row["sent"], json!(rec.sent));
        assert!(close(row["energy_left"].as_f64().unwrap(), rec.energy_left));
        let ns = timing.iter().find(|r| r.k == k).unwrap().planner_ns;
        assert!(close(
            row["planner_us"].as_f64().unwrap(),
            ns.unwrap() as f64 / 1e3
        ));
        // The safety layer's record, as traced.
        assert_eq!(row["safety"], json!(rec.safety), "k {k}");
    }

    // Totals: one row per agent, the trace's sums.
    let o = colro(&["inspect", dir, "--json"]);
    assert_ok(&o);
    let doc: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let agents = doc["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 3);
    for (i, a) in agents.iter().enumerate() {
        let recs = agent_trace(&run, i);
        let sent: u64 = recs.iter().map(|r| r.sent).sum();
        assert_eq!(a["sent"].as_u64(), Some(sent), "agent {i}");
        assert_eq!(a["steps"].as_u64(), Some(30));
        let bound = recs.iter().filter(|r| !r.safety.bound.is_empty()).count() as u64;
        assert_eq!(a["safety_bound"].as_u64(), Some(bound), "agent {i}");
    }
    // Over the whole run, the run's totals are summary.json's: the same
    // closest approach (inside steps too), violations, safety counts and
    // link grants, computed again from the traces.
    let (got, want) = (&doc["totals"], e2e::summary(&run).totals);
    for (key, value) in [
        ("min_separation_m", json!(want.min_separation_m)),
        ("separation_violations", json!(want.separation_violations)),
        ("safety_bound", json!(want.safety_bound)),
        ("safety_unmet", json!(want.safety_unmet)),
        ("link_requests", json!(want.link_requests)),
        ("links_granted", json!(want.links_granted)),
    ] {
        assert_eq!(got[key], value, "{key}");
    }
    assert!(got["min_separation_m"].as_f64().unwrap() > 0.0);
    let (req, granted) = (want.link_requests, want.links_granted);
    if req > 0 {
        let pct = 100.0 * granted as f64 / req as f64;
        assert!(close(got["link_grant_pct"].as_f64().unwrap(), pct));
    } else {
        assert!(got["link_grant_pct"].is_null());
    }
    let per_agent: u64 = agents
        .iter()
        .map(|a| a["links_granted"].as_u64().unwrap())
        .sum();
    assert_eq!(per_agent, granted);
    // Over disjoint ranges the violations add up to the run's.
    let viol = |steps: &str| -> u64 {
        let o = colro(&["inspect", dir, "--steps", steps, "--json"]);
        assert_ok(&o);
        let d: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        d["totals"]["separation_violations"].as_u64().unwrap()
    };
    assert_eq!(viol("0..15") + viol("15.."), want.separation_violations);
    let o = colro(&["inspect", dir]);
    assert_ok(&o);
    let text = stdout(&o);
    for col in ["grant", "min_sep", "bound", "unmet", "run: min separation"] {
        assert!(text.contains(col), "{col} missing:\n{text}");
    }

    // The table names its columns and has one line per step.
    let o = colro(&["inspect", dir, "--agent", "0", "--steps", "0..=4"]);
    assert_ok(&o);
    let text = stdout(&o);
    for col in [
        "x_m", "err_m", "trP_m2", "active", "energy", "plan_us", "rej",
    ] {
        assert!(text.contains(col), "{col} missing:\n{text}");
    }
    let lines = text
        .lines()
        .filter(|l| {
            l.split_whitespace()
                .next()
                .is_some_and(|w| w.parse::<u64>().is_ok())
        })
        .count();
    assert_eq!(lines, 5, "{text}");

    // An agent the run does not have is a bad argument: exit 2, naming the agents it has.
    let o = colro(&["inspect", dir, "--agent", "9"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--agent 9") && err.contains("ids 0 to 2"),
        "{err}"
    );
}

#[test]
fn summary_of_a_study_directory_says_what_it_is() {
    // `colro summary` of a Monte Carlo or sweep
    // directory is a bad argument that names the directory's kind.
    let base = fresh_dir("summary-kinds");
    let mc = base.join("mc");
    assert_ok(&colro(&[
        "monte-carlo",
        LAUNCH,
        "--runs",
        "1",
        "--set",
        "steps=5",
        "--out",
        mc.to_str().unwrap(),
    ]));
    let sw = base.join("sweep");
    assert_ok(&colro(&[
        "sweep",
        LAUNCH,
        "--p",
        "0.2",
        "--seeds",
        "1",
        "--set",
        "steps=5",
        "--out",
        sw.to_str().unwrap(),
    ]));
    for (dir, kind) in [(&mc, "a Monte Carlo directory"), (&sw, "a sweep directory")] {
        let o = colro(&["summary", dir.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(kind) && err.contains("colro plot"), "{err}");
    }
}

#[test]
fn inspect_names_the_broken_file_and_line() {
    let run = short_run("broken", &[]);
    let dir = run.to_str().unwrap();

    // Cut agent-0.jsonl in the middle of its 20th line, as a killed agent would.
    let path = run.join("agent-0.jsonl");
    let text = fs::read_to_string(&path).unwrap();
    let start: usize = text.split_inclusive('\n').take(19).map(str::len).sum();
    let line20 = text[start..].split_inclusive('\n').next().unwrap();
    fs::write(&path, &text[..start + line20.len() / 2]).unwrap();
    let o = colro(&["inspect", dir]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("agent-0.jsonl:20"),
        "expected file:line, got:\n{}",
        stderr(&o)
    );
    // The plot reads the same traces and fails the same way.
    let o = colro(&["plot", dir]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("agent-0.jsonl:20"), "{}", stderr(&o));

    // Another agent is still readable; a missing trace is named.
    assert_ok(&colro(&["inspect", dir, "--agent", "1"]));
    fs::remove_file(run.join("agent-2.jsonl")).unwrap();
    let o = colro(&["inspect", dir, "--agent", "2"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("agent-2.jsonl") && stderr(&o).contains("missing"),
        "{}",
        stderr(&o)
    );

    // Bad --steps: unparsable or empty (a usage error), or past the run.
    for bad in ["5..2", "a..b"] {
        let o = colro(&["inspect", dir, "--agent", "1", "--steps", bad]);
        assert_eq!(o.status.code(), Some(2), "--steps {bad}");
        assert!(stderr(&o).contains("--steps"), "{}", stderr(&o));
    }
    let o = colro(&["inspect", dir, "--agent", "1", "--steps", "40..50"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("40..50") && stderr(&o).contains("0..=29"),
        "{}",
        stderr(&o)
    );
    let o = colro(&["inspect", dir, "--agent", "7"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("3 agent"), "{}", stderr(&o));
}

#[test]
fn sweep_writes_one_row_per_p_and_seed() {
    let out = fresh_dir("sweep").join("sweep");
    let o = colro(&[
        "sweep",
        LAUNCH,
        "--p",
        "0.5,0.01",
        "--seeds",
        "2",
        "--set",
        "steps=20",
        "--threads",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let (header, rows) = read_table(&out.join("sweep.csv"));
    for col in [
        "p",
        "seed",
        "mode",
        "mean_error_m",
        "rmse_position_m",
        "mean_trace_position_m2",
        "energy_used",
        "messages_sent",
        "link_duty",
        "min_separation_m",
        "separation_violations",
        "link_requests",
        "links_granted",
        "gospa_connected_m",
        "gospa_m",
        "gospa_missed_m2",
        "gospa_false_m2",
        "id_switches",
        "track_losses",
        "false_track_steps",
    ] {
        assert!(header.iter().any(|h| h == col), "sweep.csv lacks {col}");
    }
    // The columns added later come last, the older ones keep their places.
    assert_eq!(header[..3], ["p", "seed", "mode"]);
    assert_eq!(header[header.len() - 7], "gospa_connected_m");
    assert_eq!(header[header.len() - 1], "false_track_steps");
    let at = |name: &str| header.iter().position(|h| h == name).unwrap();
    let mut keys: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| {
            (
                r[at("mode")].to_string(),
                r[at("p")].to_string(),
                r[at("seed")].to_string(),
            )
        })
        .collect();
    keys.sort();
    let want = |m: &str, p: &str, s: &str| (m.to_string(), p.to_string(), s.to_string());
    assert_eq!(
        keys,
        vec![
            want("centralized", "", "1"),
            want("centralized", "", "2"),
            want("colro", "0.01", "1"),
            want("colro", "0.01", "2"),
            want("colro", "0.5", "1"),
            want("colro", "0.5", "2"),
            want("no-comm", "", "1"),
            want("no-comm", "", "2"),
        ]
    );
    for r in &rows {
        let e: f64 = r[at("mean_error_m")].parse().unwrap();
        assert!(e.is_finite() && e > 0.0);
        if r[at("mode")] == "no-comm" {
            assert_eq!(r[at("messages_sent")], "0");
            assert_eq!(r[at("link_requests")], "0");
        }
        let sep: f64 = r[at("min_separation_m")].parse().unwrap();
        assert!(sep.is_finite() && sep > 0.0);
        let req: u64 = r[at("link_requests")].parse().unwrap();
        let granted: u64 = r[at("links_granted")].parse().unwrap();
        assert!(granted <= req);
    }
    let v: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert!(v["non_dominated"].is_boolean());
    assert!(v["dominated"].is_array());
    // The overrides are recorded, so a front says what it was run under.
    assert_eq!(v["sets"], serde_json::json!(["steps=20"]));
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    assert_eq!(points[0]["p"].as_f64(), Some(0.01));
    assert_eq!(points[0]["runs"].as_u64(), Some(2));
    // A point's separation is the least of its runs', its violations and
    // grants their sums.
    for pt in points {
        let p = pt["p"].as_f64().unwrap().to_string();
        let mine: Vec<&Vec<String>> = rows.iter().filter(|r| r[at("p")] == p).collect();
        assert_eq!(mine.len(), 2);
        let least = mine
            .iter()
            .map(|r| r[at("min_separation_m")].parse::<f64>().unwrap())
            .fold(f64::INFINITY, f64::min);
        assert_eq!(pt["min_separation_m"].as_f64(), Some(least), "{pt}");
        let sum = |col: &str| -> u64 {
            mine.iter()
                .map(|r| r[at(col)].parse::<u64>().unwrap())
                .sum()
        };
        assert_eq!(
            pt["separation_violations"].as_u64(),
            Some(sum("separation_violations"))
        );
        assert_eq!(pt["link_requests"].as_u64(), Some(sum("link_requests")));
        assert_eq!(pt["links_granted"].as_u64(), Some(sum("links_granted")));
    }
    assert_eq!(v["references"].as_array().unwrap().len(), 2);
    assert!(stdout(&o).contains("front over p"), "{}", stdout(&o));
    assert_figure(&out.join("pareto.png"));
    // `colro plot` on a sweep directory redraws the front.
    assert_ok(&colro(&["plot", out.to_str().unwrap()]));
    assert_figure(&out.join("figures/pareto.png"));
}

#[test]
fn compare_pairs_two_sweeps_run_by_run() {
    let base = fresh_dir("compare");
    let sweep = |solver: &str| {
        let out = base.join(solver);
        let set = format!("planner.solver=\"{solver}\"");
        assert_ok(&colro(&[
            "sweep",
            LAUNCH,
            "--p",
            "0.5,0.05",
            "--seeds",
            "2",
            "--set",
            "steps=20",
            "--set",
            &set,
            // Under "both" the two solvers' energies over these two p
            // overlap, so that the equal-energy pairing has runs to pair
            // (what is tested here is the pairing, not the rule).
            "--set",
            "planner.link-rule=\"both\"",
            // A small swarm keeps the debug build quick.
            "--set",
            "planner.pso.particles=6",
            "--set",
            "planner.pso.iterations=3",
            "--threads",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]));
        out
    };
    let (a, b) = (sweep("dp"), sweep("pso"));
    let o = colro(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--json",
    ]);
    assert_ok(&o);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    // Labelled by the solver each sweep.json records.
    assert!(v["a"].as_str().unwrap().starts_with("dp ("), "{}", v["a"]);
    assert!(v["b"].as_str().unwrap().starts_with("pso ("), "{}", v["b"]);
    assert_eq!(
        (v["unpaired_a"].as_u64(), v["unpaired_b"].as_u64()),
        (Some(0), Some(0))
    );
    // 4 metrics × (2 p values + pooled); the reference modes are not paired.
    let cells = v["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 12);
    // Each cell's means are the means of the matching sweep.csv rows.
    let col_mean = |dir: &Path, metric: &str, p: Option<&str>| -> f64 {
        let (h, rows) = read_table(&dir.join("sweep.csv"));
        let at = |n: &str| h.iter().position(|x| x == n).unwrap();
        let vals: Vec<f64> = rows
            .iter()
            .filter(|r| r[at("mode")] == "colro" && p.is_none_or(|p| r[at("p")] == p))
            .map(|r| r[at(metric)].parse().unwrap())
            .collect();
        vals.iter().sum::<f64>() / vals.len() as f64
    };
    for c in cells {
        let metric = c["metric"].as_str().unwrap();
        let p = c["p"].as_f64().map(|p| p.to_string());
        let want_pairs = if p.is_some() { 2 } else { 4 };
        assert_eq!(c["pairs"].as_u64(), Some(want_pairs), "{c}");
        for (side, dir) in [("mean_a", &a), ("mean_b", &b)] {
            let want = col_mean(dir, metric, p.as_deref());
            let got = c[side].as_f64().unwrap();
            assert!(close(got, want), "{metric} {p:?} {side}: {got} vs {want}");
        }
    }
    // At equal energy: every run of the side whose energies are used is
    // either paired with the other's curve or counted as left out.
    let matched = v["equal_energy"].as_array().unwrap();
    assert!(!matched.is_empty());
    for m in matched {
        assert!(["a", "b"].contains(&m["at"].as_str().unwrap()), "{m}");
        let runs = if m["p"].is_null() { 4 } else { 2 };
        let (pairs, out) = (
            m["pairs"].as_u64().unwrap(),
            m["left_out"].as_u64().unwrap(),
        );
        assert!(pairs >= 1 && pairs + out == runs, "{m}");
    }
    let o = colro(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(stdout(&o).contains("at equal energy"), "{}", stdout(&o));
    // The two fronts in one figure.
    let figs = base.join("figs");
    assert_ok(&colro(&[
        "plot",
        a.to_str().unwrap(),
        "--baseline",
        b.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]));
    assert_figure(&figs.join("pareto.png"));
    // A directory that is not a sweep: an error naming the missing file.
    let o = colro(&[
        "compare",
        a.to_str().unwrap(),
        base.join("nope").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("sweep.csv: no such file"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn an_unknown_solver_or_mode_is_refused_with_the_known_ones() {
    let out = fresh_dir("bad-enum").join("mc");
    let o = colro(&[
        "monte-carlo",
        LAUNCH,
        "--runs",
        "1",
        "--solvers",
        "dp,greedy",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("invalid value 'greedy' for '--solvers")
            && stderr(&o).contains("[possible values: dp, pso, exhaustive, fixed]"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists(), "nothing was started");
    let o = colro(&["run", LAUNCH, "--mode", "nocomm", "--in-process"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("[possible values: colro, centralized, no-comm]"),
        "{}",
        stderr(&o)
    );
}

/// A run directory written before the planner's keys moved into
/// `[planner.dp]` and `[planner.pso]` (its launch.toml with the flat
/// `beam-width`, `pso-particles`, …) still opens: summary, inspect and
/// plot read it (colro_core::settings::parse_saved).
#[test]
fn a_run_of_an_older_colro_with_the_flat_planner_keys_still_opens() {
    let dir = short_run("old-keys", &[]);
    let path = dir.join("launch.toml");
    let now = std::fs::read_to_string(&path).unwrap();
    // Today's file back to the old layout: the two sub-tables' keys in
    // [planner] (it is followed by [planner.dp], then [planner.pso]), pso's
    // with their old prefix.
    let mut old = String::new();
    let mut section = "";
    for line in now.lines() {
        if line.starts_with('[') {
            section = line;
            if line == "[planner.dp]" || line == "[planner.pso]" {
                continue;
            }
        }
        match section {
            "[planner.pso]" if line.contains(" = ") => old += &format!("pso-{line}\n"),
            _ => old += &format!("{line}\n"),
        }
    }
    assert!(old.contains("\npso-particles = ") && old.contains("\nbeam-width = "));
    std::fs::write(&path, old).unwrap();
    let d = dir.to_str().unwrap();
    for args in [&["summary", d][..], &["inspect", d], &["plot", d]] {
        let o = e2e::colro(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
}
