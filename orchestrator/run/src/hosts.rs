//! A run over several hosts (docs/hosts.md): which processes one
//! orchestrator starts (`colro run --only SPEC`), what such a part records
//! (`part.json`), and the process roles as public commands (`colro agent`,
//! `colro target-sim`) for starting a process by hand.
//!
//! Nothing here knows the transport: a part starts its processes with the
//! run id every host shares, and the processes find each other as they do
//! on one host. No part can see another host's processes, so no part judges
//! the run: `colro gather` does, from every part's traces.

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result};
use clap::Args;
use colro_core::settings::Settings;
use serde::{Deserialize, Serialize};

use colro_data::Usage;
use colro_data::rundir::{PART, RunDirError};

/// The processes of a run one orchestrator starts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Roles {
    pub target_sim: bool,
    /// Agent ids, ascending.
    pub agents: Vec<usize>,
}

impl Roles {
    /// Every process of a run of `n` UAVs.
    pub fn all(n: usize) -> Self {
        Roles {
            target_sim: true,
            agents: (0..n).collect(),
        }
    }

    pub fn is_all(&self, n: usize) -> bool {
        *self == Roles::all(n)
    }
}

/// Where `--only`'s items are explained, for its errors.
const ONLY_FORM: &str = "items are `target-sim` and `agents=I` or `agents=A-B`, comma-separated";

/// `--only SPEC` against a run of `n` UAVs: `target-sim`, `agents=I` and
/// `agents=A-B` (inclusive), comma-separated; each process at most once.
pub fn parse_only(spec: &str, n: usize) -> Result<Roles, Usage> {
    let bad = |why: String| Usage(format!("--only {spec}: {why}"));
    let mut roles = Roles {
        target_sim: false,
        agents: Vec::new(),
    };
    // Which item named each agent, to name both when one is named twice.
    let mut named_by: Vec<Option<&str>> = vec![None; n];
    for item in spec.split(',').map(str::trim) {
        if item.is_empty() {
            return Err(bad(format!("an empty item ({ONLY_FORM})")));
        }
        if item == "target-sim" {
            if roles.target_sim {
                return Err(bad("`target-sim` is named twice".into()));
            }
            roles.target_sim = true;
            continue;
        }
        let Some(range) = item.strip_prefix("agents=") else {
            return Err(bad(format!("`{item}` is not an item ({ONLY_FORM})")));
        };
        let num = |x: &str| -> Result<usize, Usage> {
            x.trim()
                .parse()
                .map_err(|_| bad(format!("`{x}` in `{item}` is not an agent id")))
        };
        let (a, b) = match range.split_once('-') {
            Some((a, b)) => (num(a)?, num(b)?),
            None => {
                let i = num(range)?;
                (i, i)
            }
        };
        if a > b {
            return Err(bad(format!("`{item}`: {a} is above {b}")));
        }
        if b >= n {
            return Err(bad(format!(
                "`{item}`: the launch file has {n} UAV(s), agents 0-{}",
                n.saturating_sub(1)
            )));
        }
        for (i, slot) in named_by.iter_mut().enumerate().take(b + 1).skip(a) {
            if let Some(first) = slot {
                return Err(bad(format!(
                    "agent {i} is named twice (`{first}` and `{item}`)"
                )));
            }
            *slot = Some(item);
        }
    }
    roles.agents = (0..n).filter(|&i| named_by[i].is_some()).collect();
    Ok(roles)
}

/// `part.json`: what one orchestrator of a run over several hosts started
/// and how it ended, written when its processes have ended (not when it
/// was interrupted, or target-sim failed: such a part cannot be gathered).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Part {
    pub run_id: String,
    /// `--only` as given.
    pub only: String,
    pub target_sim: bool,
    pub agents: Vec<usize>,
    pub scenario: String,
    pub seed: u64,
    pub n: usize,
    /// The machine it ran on (for people; gather does not check it).
    pub host: String,
    /// This part's wall time, s.
    pub wall_s: f64,
    /// Its agents whose process failed at least once.
    pub failed: Vec<u32>,
    /// Its agents restarted, once per restart.
    pub restarts: Vec<u32>,
    /// target-sim's exit code, when this part started it.
    pub target_sim_exit: Option<i32>,
}

impl Part {
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let p = dir.join(PART);
        let text = serde_json::to_string_pretty(self).context("serializing part.json")?;
        fs::write(&p, text + "\n").with_context(|| format!("writing {}", p.display()))?;
        Ok(p)
    }

    /// The part in `dir`; a usage error if it has none.
    pub fn read(dir: &Path) -> Result<Part> {
        let p = dir.join(PART);
        let text = fs::read_to_string(&p).map_err(|e| {
            Usage(format!(
                "{}: no {PART} ({e}): not a part of a run (`colro run --only` writes it when its processes have ended)",
                dir.display()
            ))
        })?;
        Ok(serde_json::from_str(&text)
            .map_err(|e| Usage(format!("{}: not a part manifest: {e}", p.display())))?)
    }

    /// "target-sim, agents 0, 1".
    pub fn describe(&self) -> String {
        let mut v = Vec::new();
        if self.target_sim {
            v.push("target-sim".to_string());
        }
        if !self.agents.is_empty() {
            let ids: Vec<String> = self.agents.iter().map(usize::to_string).collect();
            v.push(format!("agents {}", ids.join(", ")));
        }
        v.join(", ")
    }
}

/// A part's directory is not a run's: what reads one whole run (summary,
/// inspect, plot) refuses it by name and says what to do instead.
pub fn refuse_part(dir: &Path) -> Result<()> {
    if dir.join(PART).is_file()
        && !dir.join("summary.json").is_file()
        && let Ok(p) = Part::read(dir)
    {
        return Err(Usage(format!(
            "{} is one part of run {} ({}), not a whole run: gather every host's part first, \
             `colro gather {0} OTHER_PART… --out RUN_DIR` (docs/hosts.md)",
            dir.display(),
            p.run_id,
            p.describe()
        ))
        .into());
    }
    Ok(())
}

/// This machine's name, for `part.json`.
pub fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most `len` bytes into our buffer.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if r != 0 {
        return String::new();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

/// What a process started by hand shares with every other process of its
/// run, on any host.
#[derive(Args, Debug)]
pub struct RoleArgs {
    /// Run id: the same for every process of the run, on every host, and
    /// used by no other run at the same time ([a-z0-9-], at most 24);
    /// default: $COLRO_RUN_ID.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Where this process writes its traces (default: runs/RUN_ID); the
    /// resolved launch file goes there as launch.toml.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the launch file's seed (every host must give the same).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override any launch-file key, as `colro run --set` (every host the same).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Replace this process's own files of an earlier run in OUT (its
    /// trace and timing file; nothing else).
    #[arg(long)]
    pub force: bool,
}

/// `colro agent`: one UAV.
#[derive(Args, Debug)]
pub struct AgentCmd {
    /// Launch file (the same on every host).
    #[arg(long)]
    pub launch: PathBuf,
    /// Which UAV: its id, from 0 to n − 1.
    #[arg(long)]
    pub id: usize,
    #[command(flatten)]
    pub common: RoleArgs,
    /// A restarted agent: append to its trace, take its position from
    /// target-sim's next message, start its filter afresh (what `colro run
    /// --restart` passes).
    #[arg(long)]
    pub rejoin: bool,
}

/// `colro target-sim`: the ground truth and the sensors.
#[derive(Args, Debug)]
pub struct TargetSimCmd {
    /// Launch file (the same on every host).
    #[arg(long)]
    pub launch: PathBuf,
    #[command(flatten)]
    pub common: RoleArgs,
}

/// The environment variable a host's shell may set the run id in.
pub const RUN_ID_VAR: &str = "COLRO_RUN_ID";

impl RoleArgs {
    /// `--run-id`, else `$COLRO_RUN_ID`: no default could be the same on
    /// every host and new for every run.
    fn run_id(&self) -> Result<String> {
        match (&self.run_id, std::env::var(RUN_ID_VAR)) {
            (Some(r), _) => Ok(r.clone()),
            (None, Ok(r)) if !r.is_empty() => Ok(r),
            _ => Err(Usage(format!(
                "--run-id: required (or {RUN_ID_VAR} set): the id every process of the run shares, on every host"
            ))
            .into()),
        }
    }
}

/// The run directory of a process started by hand, ready for it: the run
/// id checked, the launch file resolved and passed by `check`, its copy in
/// OUT (written, or found equal), OUT not another live colro's, and none of
/// `own` files there unless `keep` (a rejoin appends) or `--force` (they
/// go). Returns OUT and the copy's path.
fn prepare(
    launch: &Path,
    common: &RoleArgs,
    own: &[String],
    keep: bool,
    check: impl FnOnce(&Settings) -> Result<()>,
) -> Result<(String, PathBuf, PathBuf)> {
    let run_id = common.run_id()?;
    msgs::check_run_id(&run_id).map_err(|e| RunDirError::BadRunId(e.to_string()))?;
    let mut sets = common.set.clone();
    if let Some(s) = common.seed {
        sets.push(format!("seed={s}"));
    }
    let settings = colro_data::files::resolve(launch, &sets)?;
    check(&settings)?;
    let out = common
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_id));
    // The directory of a live `colro run` is its own, unless that run
    // is the one that started us.
    colro_data::rundir::check_not_held(&out, std::os::unix::process::parent_id())?;
    fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let copy = out.join("launch.toml");
    let text = settings.to_toml();
    // `colro run` passes its own copy: nothing to compare or write.
    let is_copy = fs::canonicalize(launch)
        .ok()
        .is_some_and(|l| fs::canonicalize(&copy).ok() == Some(l));
    if !is_copy {
        match fs::read_to_string(&copy) {
            Ok(old) if old == text => {}
            Ok(_) => {
                return Err(Usage(format!(
                    "{}: the launch file of another run (not {} as resolved with --seed/--set); \
                     choose another --out",
                    copy.display(),
                    launch.display()
                ))
                .into());
            }
            // Written whole under a name of ours, then renamed: a process
            // starting beside us reads the whole file or none.
            Err(_) => {
                let tmp = out.join(format!(".launch.toml.{}", std::process::id()));
                let mut f = fs::File::create(&tmp)
                    .with_context(|| format!("creating {}", tmp.display()))?;
                f.write_all(text.as_bytes())
                    .with_context(|| format!("writing {}", tmp.display()))?;
                fs::rename(&tmp, &copy).with_context(|| format!("writing {}", copy.display()))?;
            }
        }
    }
    if !keep {
        let there: Vec<&String> = own.iter().filter(|f| out.join(f).exists()).collect();
        if !there.is_empty() && !common.force {
            let names: Vec<&str> = there.iter().map(|s| s.as_str()).collect();
            return Err(RunDirError::Earlier {
                dir: out.display().to_string(),
                names: names.join(", "),
            }
            .into());
        }
        for f in there {
            let p = out.join(f);
            fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
    }
    Ok((run_id, out, copy))
}

/// `colro agent`: check and prepare, then run the agent library's own
/// process (its exit codes are docs/protocol.md's).
pub fn agent(cmd: AgentCmd) -> Result<ExitCode> {
    let own = [
        format!("agent-{}.jsonl", cmd.id),
        format!("agent-{}.timing.jsonl", cmd.id),
    ];
    let id = cmd.id;
    let (run_id, out, launch) = prepare(&cmd.launch, &cmd.common, &own, cmd.rejoin, |s| {
        let n = s.n();
        if id >= n {
            return Err(Usage(format!(
                "--id {id}: the launch file has {n} UAV(s), ids 0-{}",
                n.saturating_sub(1)
            ))
            .into());
        }
        Ok(())
    })?;
    Ok(agent::main_with(agent::Args {
        launch,
        run_id,
        id: cmd.id,
        out,
        rejoin: cmd.rejoin,
    }))
}

/// `colro target-sim`: check and prepare, then run target-sim's own process.
pub fn target_sim(cmd: TargetSimCmd) -> Result<ExitCode> {
    let own = ["truth.jsonl".to_string(), "target-sim.timing.jsonl".into()];
    let (run_id, out, launch) = prepare(&cmd.launch, &cmd.common, &own, false, |_| Ok(()))?;
    Ok(target_sim::main_with(target_sim::Args {
        launch,
        run_id,
        out,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_names_each_process_at_most_once_within_the_run() {
        let r = parse_only("target-sim,agents=0-1", 3).unwrap();
        assert_eq!(
            r,
            Roles {
                target_sim: true,
                agents: vec![0, 1]
            }
        );
        assert_eq!(
            parse_only("agents=4, agents=0-2", 5).unwrap().agents,
            [0, 1, 2, 4]
        );
        assert!(parse_only("target-sim,agents=0-2", 3).unwrap().is_all(3));
        assert!(!parse_only("agents=0-2", 3).unwrap().is_all(3));
        for (spec, says) in [
            ("agents=5-9", "3 UAV(s)"),
            ("agents=3", "3 UAV(s)"),
            ("agents=0-1,agents=1", "agent 1 is named twice"),
            ("target-sim,target-sim", "`target-sim` is named twice"),
            ("agents=2-1", "2 is above 1"),
            ("", "empty item"),
            ("agents=0,", "empty item"),
            ("drones=1", "`drones=1` is not an item"),
            ("agents=x", "`x` in `agents=x` is not an agent id"),
            ("agents=-1", "is not an agent id"),
        ] {
            let e = parse_only(spec, 3).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--only {spec}: ")), "{e}");
            assert!(e.contains(says), "{spec}: {e}");
        }
    }
}
