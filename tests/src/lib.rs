//! Helpers for the end-to-end tests: build the real binaries once, run
//! `colro` in a fresh directory with a run id of the test's own.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The directory holding `colro`, `agent` and `target-sim`, built for the
/// profile these tests were built with. `cargo test` builds only the
/// binaries of the package under test, so the others are built here, once.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable");
        // target/<profile>/deps/<test> → target/<profile>
        let dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target dir")
            .to_path_buf();
        let release = dir.file_name().is_some_and(|n| n == "release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        // The whole workspace's binaries, so that features unify as in
        // the `cargo test --workspace` that built these tests and the
        // dependencies are not built a second time with other features.
        cmd.args(["build", "--quiet", "--workspace", "--bins"]);
        if release {
            cmd.arg("--release");
        }
        // The zenoh tests spawn binaries that carry the transport (msgs'
        // feature; every binary links msgs).
        if cfg!(feature = "zenoh") {
            cmd.args(["--features", "msgs/zenoh"]);
        }
        cmd.current_dir(workspace());
        let status = cmd.status().expect("running cargo build");
        assert!(status.success(), "building the binaries failed");
        dir
    })
}

/// The workspace root (for launch/).
pub fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace")
        .to_path_buf()
}

/// A fresh, empty directory for one test's run.
pub fn fresh_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("colro-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("creating test dir");
    d
}

/// Run `colro` with `args`; it spawns its processes as `colro agent` and
/// `colro target-sim`.
pub fn colro(args: &[&str]) -> Output {
    colro_with(args, false)
}

/// Run `colro` with `args`; with `standalone`, it spawns the separate
/// `agent` and `target-sim` binaries instead (COLRO_BIN_DIR).
pub fn colro_with(args: &[&str], standalone: bool) -> Output {
    let mut cmd = Command::new(bin_dir().join("colro"));
    cmd.args(args)
        .current_dir(workspace())
        .env_remove("COLRO_BIN_DIR");
    if standalone {
        cmd.env("COLRO_BIN_DIR", bin_dir());
    }
    cmd.output().expect("running colro")
}

/// A run id unique to this test process and `name`.
pub fn run_id(name: &str) -> String {
    format!("t{:x}-{name}", std::process::id())
}

/// `colro run LAUNCH` into a fresh directory of the test's own, with its
/// own run id, quiet, plus `extra`; `standalone` as in [`colro_with`].
/// Panics unless it succeeds; returns the run directory.
pub fn run_launch(launch: &str, name: &str, extra: &[&str], standalone: bool) -> PathBuf {
    let out = fresh_dir(name).join("run");
    let id = run_id(name);
    let mut args = vec![
        "run",
        launch,
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &id,
        "--quiet",
    ];
    args.extend_from_slice(extra);
    assert_ok(&colro_with(&args, standalone));
    out
}

/// Lines of a JSONL file parsed as JSON values.
pub fn jsonl(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect()
}

pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "colro failed: {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
