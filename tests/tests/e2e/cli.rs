//! End to end: the command line itself: completion
//! scripts, the examples in `--help`, and `--json` on stdout.

use std::path::Path;
use std::process::{Command, Output, Stdio};

use e2e::{assert_ok, bin_dir, colro, fresh_dir, run_id, workspace};
use serde_json::Value;

/// The subcommands a user sees (`colro --help`); `bench-echo` is hidden.
const VISIBLE: [&str; 15] = [
    "run",
    "gather",
    "agent",
    "target-sim",
    "clean",
    "summary",
    "inspect",
    "plot",
    "sweep",
    "compare",
    "monte-carlo",
    "merge",
    "bench",
    "completions",
    "help",
];

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `colro --help` ends with the exit codes, word for word the README's.
#[test]
fn help_and_readme_give_the_same_exit_codes() {
    let words = |s: &str| {
        s.split_whitespace()
            .map(|w| w.replace('`', ""))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let help = stdout(&colro(&["--help"]));
    let readme = std::fs::read_to_string(workspace().join("README.md")).unwrap();
    let (help, readme) = (words(&help), words(&readme));
    let from = |text: &str, start: &str, end: &str| -> String {
        let i = text
            .find(start)
            .unwrap_or_else(|| panic!("no `{start}` in {text}"));
        let j = text[i..]
            .find(end)
            .unwrap_or_else(|| panic!("no `{end}` after `{start}`"));
        text[i + start.len()..i + j].to_string()
    };
    let codes = |text: &str, start: &str| from(text, start, " The agents' and target-sim's");
    assert_eq!(
        codes(&help, "Exit codes:"),
        codes(&readme, "Exit codes of colro:")
    );
}

#[test]
fn completion_scripts_know_the_subcommands_and_a_bad_shell_exits_2() {
    for shell in ["bash", "zsh", "fish"] {
        let o = colro(&["completions", shell]);
        assert_ok(&o);
        let script = stdout(&o);
        for sub in VISIBLE {
            assert!(script.contains(sub), "{shell}: no {sub}");
        }
        // A flag of a subcommand, so the scripts go below the top level.
        assert!(script.contains("in-process"), "{shell}: no --in-process");
        // The process roles are public, with their own flags; the hidden
        // echo process of `bench step` is not offered.
        assert!(script.contains("rejoin"), "{shell}: no `agent --rejoin`");
        assert!(script.contains("only"), "{shell}: no `run --only`");
        assert!(
            !script.contains("bench-echo"),
            "{shell}: offers `bench-echo`"
        );
        if shell == "bash" {
            bash_completes(&script);
        }
    }
    for bad in [&["completions", "tcsh"][..], &["completions"][..]] {
        let o = colro(bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{bad:?}");
    }
    let err = stderr(&colro(&["completions", "tcsh"]));
    assert!(
        err.contains("invalid value 'tcsh'") && err.contains("bash") && err.contains("fish"),
        "{err}"
    );
}

/// bash (on every machine this runs on) loads the script, and its `_colro`
/// completes subcommands, a flag, and not the hidden `bench-echo`.
fn bash_completes(script: &str) {
    let f = fresh_dir("completions").join("colro.bash");
    std::fs::write(&f, script).unwrap();
    // _colro's arguments: the command, the word completed, the one before.
    let probe = r#"
        source "$1" || exit 9
        complete_at() { COMP_WORDS=("$@"); COMP_CWORD=$(($# - 1)); COMPREPLY=();
                        _colro colro "${@: -1}" "${@: -2:1}"; echo "${COMPREPLY[*]}"; }
        complete_at colro mon
        complete_at colro run --in
        complete_at colro a
        complete_at colro target
        complete_at colro bench-e
    "#;
    let o = Command::new("bash")
        .args(["-c", probe, "probe"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<String> = stdout(&o).lines().map(str::to_string).collect();
    assert_eq!(
        lines,
        ["monte-carlo", "--in-process", "agent", "target-sim", ""],
        "{}",
        stderr(&o)
    );
}

/// The example lines of `colro SUB --help`: `  $ …`, without the `$ `.
fn examples(sub: &str) -> Vec<String> {
    let o = colro(&[sub, "--help"]);
    assert_ok(&o);
    stdout(&o)
        .lines()
        .filter_map(|l| l.strip_prefix("  $ "))
        .map(str::to_string)
        .collect()
}

/// The `colro …` command of an example line (after a leading `wait &&`):
/// its arguments up to a pipe,
/// a redirection, `)` of a process substitution, `&&` or a final `&`; and
/// whether it is started in the background (`… &`).
fn colro_args(line: &str) -> (Vec<String>, bool) {
    let at = line
        .find("colro ")
        .unwrap_or_else(|| panic!("no colro in {line}"));
    let rest = &line[at + "colro ".len()..];
    let (rest, background) = match rest.trim_end().strip_suffix(" &") {
        Some(r) => (r, true),
        None => (rest, false),
    };
    let end = ["|", ">", ")", "&&"]
        .iter()
        .filter_map(|s| rest.find(s))
        .min()
        .unwrap_or(rest.len());
    let args = rest[..end].split_whitespace().map(str::to_string).collect();
    (args, background)
}

/// An example's `--run-id X` made this test process's own (`X` stays in
/// it), so that no other run on the machine shares it.
fn own_run_id(args: &mut [String], ids: &mut Vec<String>) {
    for i in 1..args.len() {
        if args[i - 1] == "--run-id" {
            args[i] = run_id(&args[i]);
            if !ids.contains(&args[i]) {
                ids.push(args[i].clone());
            }
        }
    }
}

/// Start an example in the background and wait until it says it is up:
/// target-sim prints READY, a `run --only` with target-sim says so on
/// stderr (the next line's processes may start then, not before); a
/// background agent is not waited for.
fn start_background(root: &Path, args: &[String]) -> std::process::Child {
    use std::io::{BufRead, BufReader, Read};
    let mut cmd = Command::new(bin_dir().join("colro"));
    cmd.args(args).current_dir(root).stdin(Stdio::null());
    let marker = if args[0] == "target-sim" {
        cmd.stdout(Stdio::piped()).stderr(Stdio::null());
        Some("READY")
    } else if args.iter().any(|a| a.contains("target-sim")) {
        cmd.stderr(Stdio::piped()).stdout(Stdio::null());
        Some("target-sim is up")
    } else {
        cmd.stdout(Stdio::null()).stderr(Stdio::null());
        None
    };
    let mut child = cmd.spawn().unwrap();
    let Some(marker) = marker else {
        return child;
    };
    let stream: Box<dyn Read + Send> = match child.stdout.take() {
        Some(s) => Box::new(s),
        None => Box::new(child.stderr.take().unwrap()),
    };
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    loop {
        match rx.recv_timeout(std::time::Duration::from_secs(60)) {
            Ok(line) if line.contains(marker) => return child,
            Ok(_) => {}
            Err(_) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("{args:?}: no `{marker}` within 60 s");
            }
        }
    }
}

#[test]
fn the_help_examples_work_from_the_project_root() {
    // A project root of the test's own: launch/ is the workspace's, and
    // what the examples write (runs/…) lands in the test's directory.
    let root = fresh_dir("examples");
    std::os::unix::fs::symlink(workspace().join("launch"), root.join("launch")).unwrap();
    // `agent` and `target-sim` show the same examples, one run by hand:
    // it is run once.
    assert_eq!(examples("agent"), examples("target-sim"));
    let mut ids = Vec::new();
    // In order: later examples read the directories earlier ones wrote.
    for sub in [
        "run",
        "sweep",
        "monte-carlo",
        "merge",
        "gather",
        "agent",
        "summary",
        "inspect",
        "plot",
        "clean",
        "completions",
    ] {
        let lines = examples(sub);
        assert!(
            (2..=4).contains(&lines.len()),
            "{sub}: {} examples",
            lines.len()
        );
        let mut background: Vec<(String, std::process::Child)> = Vec::new();
        for line in lines {
            let (mut args, in_background) = colro_args(&line);
            // A bare `colro clean` would also clear the ended runs of
            // other test processes on this machine; its --dry-run runs.
            if args == ["clean"] {
                continue;
            }
            own_run_id(&mut args, &mut ids);
            // `wait && colro …`: the shell's wait for the background lines.
            if line.starts_with("wait ") {
                for (line, mut child) in background.drain(..) {
                    let status = child.wait().unwrap();
                    assert!(status.success(), "{line}: {status:?}");
                }
            }
            if in_background {
                background.push((line.clone(), start_background(&root, &args)));
                continue;
            }
            let o = Command::new(bin_dir().join("colro"))
                .args(&args)
                .current_dir(&root)
                .output()
                .unwrap();
            assert!(o.status.success(), "{line}: {:?}\n{}", o.status, stderr(&o));
            if line.contains("| jq") {
                let _: Value = serde_json::from_slice(&o.stdout)
                    .unwrap_or_else(|e| panic!("{line}: stdout is not JSON: {e}\n{}", stdout(&o)));
            }
        }
        for (line, mut child) in background {
            let status = child.wait().unwrap();
            assert!(status.success(), "{line}: {status:?}");
        }
    }
    // The runs the examples left (a run by hand cleans up nobody's files).
    for id in &ids {
        let o = Command::new(bin_dir().join("colro"))
            .args(["clean", "--run-id", id])
            .output()
            .unwrap();
        assert!(o.status.success(), "clean {id}: {}", stderr(&o));
    }
    assert!(
        root.join(format!("runs/{}/agent-2.jsonl", run_id("flight-2")))
            .is_file()
    );
    assert!(root.join("runs/flight-1/summary.json").is_file());
    assert!(root.join("runs/demo/summary.json").is_file());
    assert!(root.join("runs/demo/vs-central/links.png").is_file());
    assert!(root.join("runs/mc/figures/mc-error.png").is_file());
    let _ = std::fs::remove_dir_all(&root);
}

fn json_of(o: &Output, what: &str) -> Value {
    assert_ok(o);
    // The whole of stdout is one JSON value: a note or a table line
    // before or after it would fail to parse.
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{what}: stdout is not one JSON object: {e}\n{}", stdout(o)))
}

fn file_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn run_and_summary_json_is_the_summary_alone_on_stdout() {
    let out = fresh_dir("json").join("run");
    let out_s = out.to_str().unwrap();
    let id = run_id("json");
    // Over real processes, with --plot: its note too must keep off stdout.
    let o = colro(&[
        "run",
        "launch/multi-5uav-3tgt.toml",
        "--out",
        out_s,
        "--run-id",
        &id,
        "--set",
        "steps=30",
        "--plot",
        "--json",
    ]);
    let run = json_of(&o, "run --json");
    let err = stderr(&o);
    assert!(err.contains(&format!("run directory: {out_s}")), "{err}");
    assert!(err.contains("figures:"), "{err}");
    assert!(out.join("figures/links.png").is_file());

    let file = file_json(&out.join("summary.json"));
    // Every top-level field is summary.json's, but the run directory.
    for (k, v) in run.as_object().unwrap() {
        match k.as_str() {
            "run_dir" => assert_eq!(v, out_s),
            // Row by row, below.
            "agents" | "totals" => {}
            _ => assert_eq!(v, &file[k], "{k}"),
        }
    }
    assert_eq!(run["scenario"], "multi-5uav-3tgt");
    assert_eq!(run["steps"], 30);
    assert_eq!(run["n"], 5);
    assert_eq!(run["in_process"], false);
    // Every row is summary.json's, with the table's grant rate added.
    let agents = run["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 5);
    for (row, f) in agents.iter().zip(file["agents"].as_array().unwrap()) {
        for (k, v) in f.as_object().unwrap() {
            assert_eq!(&row[k], v, "agent {}: {k}", f["id"]);
        }
        let (req, granted) = (
            f["link_requests"].as_u64().unwrap(),
            f["links_granted"].as_u64().unwrap(),
        );
        let pct = (req > 0).then(|| 100.0 * granted as f64 / req as f64);
        assert_eq!(row["grant_pct"].as_f64(), pct);
    }
    for (k, v) in file["totals"].as_object().unwrap() {
        assert_eq!(&run["totals"][k], v, "totals: {k}");
    }
    assert!(run["totals"]["rmse_position_m"].as_f64().unwrap() > 0.0);

    // `summary --json` recomputes the same object from the files.
    let o = colro(&["summary", out_s, "--json"]);
    let again = json_of(&o, "summary --json");
    assert_eq!(again, run);
    // Without --json, the table (and no JSON).
    let o = colro(&["summary", out_s]);
    assert_ok(&o);
    assert!(
        stdout(&o).starts_with("colro run: multi-5uav-3tgt"),
        "{}",
        stdout(&o)
    );
    let _ = std::fs::remove_dir_all(out.parent().unwrap());
}

#[test]
fn sweep_and_monte_carlo_json_is_their_summary_file_alone_on_stdout() {
    let dir = fresh_dir("study-json");
    let sweep = dir.join("sweep");
    let o = colro(&[
        "sweep",
        "launch/single-3uav.toml",
        "--p",
        "0.2,1",
        "--seeds",
        "2",
        "--set",
        "steps=15",
        "--out",
        sweep.to_str().unwrap(),
        "--json",
    ]);
    let mut got = json_of(&o, "sweep --json");
    // The table went to stderr instead.
    assert!(stderr(&o).contains("wrote"), "{}", stderr(&o));
    assert_eq!(got["out"], sweep.to_str().unwrap());
    got.as_object_mut().unwrap().remove("out");
    assert_eq!(got, file_json(&sweep.join("sweep.json")));

    let mc = dir.join("mc");
    let o = colro(&[
        "monte-carlo",
        "launch/mc-dp-vs-pso.toml",
        "--runs",
        "6",
        "--set",
        "steps=15",
        "--out",
        mc.to_str().unwrap(),
        "--json",
    ]);
    let mut got = json_of(&o, "monte-carlo --json");
    assert_eq!(got["out"], mc.to_str().unwrap());
    got.as_object_mut().unwrap().remove("out");
    assert_eq!(got, file_json(&mc.join("summary.json")));
    assert_eq!(got["runs"].as_u64(), Some(6));
    // No negative zero in what colro writes.
    for f in [sweep.join("sweep.json"), mc.join("summary.json")] {
        assert!(!has_negative_zero(&file_json(&f)), "{}", f.display());
    }
}

fn has_negative_zero(v: &Value) -> bool {
    match v {
        Value::Number(x) => x.as_f64().is_some_and(|f| f == 0.0 && f.is_sign_negative()),
        Value::Array(a) => a.iter().any(has_negative_zero),
        Value::Object(o) => o.values().any(has_negative_zero),
        _ => false,
    }
}

/// Counts a study could never run, and a run directory that is not there
/// or holds no run, are bad arguments (exit 2) that write nothing: 2⁶⁴ − 1 runs is never
/// allocated, a missing run directory is not an error of the run.
#[test]
fn impossible_counts_and_missing_directories_exit_2_writing_nothing() {
    let dir = fresh_dir("badcounts");
    let out = dir.join("study");
    let o = out.to_str().unwrap();
    let cases: [(Vec<&str>, &str); 5] = [
        (
            vec![
                "monte-carlo",
                "launch/single-3uav.toml",
                "--runs",
                "18446744073709551615",
                "--out",
                o,
            ],
            "--runs",
        ),
        (
            vec![
                "sweep",
                "launch/single-3uav.toml",
                "--p",
                "0.2",
                "--seeds",
                "1000001",
                "--out",
                o,
            ],
            "--seeds",
        ),
        (vec!["inspect", o], "no such run directory"),
        (vec!["summary", o], "no such run directory"),
        (vec!["plot", o], "no such run directory"),
    ];
    for (args, says) in cases {
        let r = colro(&args);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", stderr(&r));
        assert!(stderr(&r).contains(says), "{args:?}: {}", stderr(&r));
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    // A directory that is there but holds no run (no launch.toml).
    let d = dir.to_str().unwrap();
    for cmd in ["inspect", "summary"] {
        let r = colro(&[cmd, d]);
        assert_eq!(r.status.code(), Some(2), "{cmd}: {}", stderr(&r));
        assert!(
            stderr(&r).contains("not a run directory"),
            "{cmd}: {}",
            stderr(&r)
        );
    }
}
