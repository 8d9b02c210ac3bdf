//! The README's first command prints what the README shows: its sample
//! output is checked against the command, run as the README runs it
//! (multi-process, over iceoryx2), word by word but for the figures that
//! are the machine's (the wall time, the planner's times) and the run
//! directory's path.

use e2e::{assert_ok, colro, fresh_dir, run_id, workspace};

/// The README's sample: the fenced block that opens with `colro run:`.
fn sample() -> Vec<String> {
    let readme = std::fs::read_to_string(workspace().join("README.md")).unwrap();
    let mut lines = readme.lines();
    let mut out = Vec::new();
    while let Some(line) = lines.next() {
        if line == "```" {
            let block: Vec<&str> = lines.by_ref().take_while(|l| *l != "```").collect();
            if block
                .first()
                .is_some_and(|l| l.starts_with("colro run: single-3uav"))
            {
                out = block.iter().map(|l| l.to_string()).collect();
                break;
            }
        }
    }
    assert!(!out.is_empty(), "README.md has no sample of `colro run`");
    out
}

/// A line's words without the machine's: the word after `wall`, an agent
/// row's `plan_med` and `plan_p99` (its 10th and 11th words, in µs), and
/// the run directory's path.
fn fixed(line: &str) -> Vec<String> {
    if line.starts_with("run directory:") {
        return vec!["run directory:".into()];
    }
    let words: Vec<&str> = line.split_whitespace().collect();
    let keep = |i: usize| -> bool {
        let after_wall = i > 0 && words[i - 1] == "wall";
        let planner = words.len() == 13 && (i == 9 || i == 10) && words[i].ends_with("us");
        !(after_wall || planner)
    };
    (0..words.len())
        .filter(|&i| keep(i))
        .map(|i| words[i].to_string())
        .collect()
}

#[test]
fn the_readme_shows_what_its_first_command_prints() {
    let want = sample();
    let out = fresh_dir("readme").join("demo");
    let id = run_id("readme");
    let o = colro(&[
        "run",
        "launch/single-3uav.toml",
        "--out",
        out.to_str().unwrap(),
        "--run-id",
        &id,
    ]);
    assert_ok(&o);
    let mut printed = String::from_utf8_lossy(&o.stdout).into_owned();
    printed.push_str(&String::from_utf8_lossy(&o.stderr));
    let got: Vec<&str> = printed
        .lines()
        .skip_while(|l| !l.starts_with("colro run:"))
        .take(want.len())
        .collect();
    assert_eq!(got.len(), want.len(), "printed:\n{printed}");
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(fixed(g), fixed(w), "\nprinted: {g}\nREADME:  {w}");
    }
    // The masked words are there, in their place.
    assert!(
        got[0].contains(" wall ") && got[0].ends_with(" s"),
        "{}",
        got[0]
    );
}
