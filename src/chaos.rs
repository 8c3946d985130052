//! `praxis bench chaos`: one run under a fault schedule drawn from a seed, and a verdict on
//! what the run lost. The run is served by a `praxis serve` child process of its own (so the
//! coordinator itself can be killed and restarted), with the actors' patience at 2 s.
//!
//! Faults, one at a time, 2–5 s apart (the first five are one of each kind, in an order
//! drawn from the seed; then drawn with weights 3:2:2:1:1), `--faults N` of them with
//! `--minutes` as a cap that fails the bench, or as many as `--minutes` allows:
//!
//! - `kill_actor`: SIGKILL of a random live actor (the coordinator restarts it);
//! - `stall_actor`: SIGSTOP of a random live actor until the learner reports it stalled and
//!   the coordinator has killed it, then SIGCONT of the old pid;
//! - `scale`: ScaleActors to another count in 1 ..= `max_actors`;
//! - `kill_learner`: SIGKILL of the learner (the run fails), then ResumeRun;
//! - `kill_coordinator`: SIGKILL of `praxis serve` (its run processes get SIGTERM), a new
//!   `praxis serve` on the same runs root, which rediscovers the run, then ResumeRun.
//!
//! After each fault the bench waits for the run's next epoch (what it reports as the time
//! lost to the fault). At the end it stops the run and the server and checks metrics.csv
//! and the machine. Must be 0: `epochs_missing` and `epochs_duplicated` (metrics.csv holds
//! epochs 1..=last once each), `wrong_version_accepted` (the learner's count of batch
//! segments of another version than the epoch's, `wire/wrong_version_accepted`),
//! `steps_mismatch_epochs` (epochs whose accepted steps are fewer than the actors' markers
//! report, or whose total does not continue the previous epoch's), `shm_left` (the run's
//! iceoryx2 files in /dev/shm and the iceoryx2 root) and `orphans` (processes naming the run's
//! folder).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use praxis_policy::rng::Rng;
use praxis_proto::config::{Algo, Task};
use praxis_proto::grpc::{
    GetRunRequest, ResumeRunRequest, RunSpec, RunState, RunStatus, ScaleActorsRequest, StartRunRequest, StopRunRequest,
};
use serde_json::json;

use crate::client::{Client, connect};
use praxis_coordinator::cleanup::processes_naming;

#[derive(Debug, Args)]
pub struct ChaosArgs {
    #[arg(long, default_value = "reach")]
    pub task: Task,
    /// Algorithm [default: dsr (downstream variant, the main job's skills) for tasks with
    /// demonstrations, ppo for reach].
    #[arg(long)]
    pub algo: Option<Algo>,
    /// How long faults are injected; with --faults, the most the faults may take (the
    /// bench fails past it).
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f64,
    /// Inject exactly this many faults (at least 5: one of each kind first).
    #[arg(long)]
    pub faults: Option<u64>,
    /// Seed of the fault schedule and of the run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Actors at the start.
    #[arg(long, default_value_t = 2)]
    pub actors: u32,
    /// The most actors a scale fault sets (at most the run's max_actors, 2 per core and at least 4).
    #[arg(long, default_value_t = 3)]
    pub max_actors: u32,
    #[arg(long, default_value_t = 2048)]
    pub steps_per_epoch: u64,
    /// A skills file for skill-based algos [default: the main job's, made or reused].
    #[arg(long)]
    pub skills: Option<PathBuf>,
}

/// How long a fault may take to heal (the next epoch) before the bench calls the run stuck.
const RECOVERY_TIMEOUT: Duration = Duration::from_secs(180);
const KINDS: [&str; 5] = ["kill_actor", "stall_actor", "scale", "kill_learner", "kill_coordinator"];
const WEIGHTS: [u64; 5] = [3, 2, 2, 1, 1];

/// A `praxis serve` child on 127.0.0.1:0 and its address.
struct Server {
    child: Child,
    address: String,
}

impl Server {
    fn start(runs_root: &Path, skills_root: &Path) -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        let mut child = Command::new(exe)
            .args(["serve", "--bind", "127.0.0.1:0", "--runs-root"])
            .arg(runs_root)
            .arg("--skills-root")
            .arg(skills_root)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .context("starting praxis serve")?;
        let mut line = String::new();
        BufReader::new(child.stdout.as_mut().expect("piped stdout")).read_line(&mut line)?;
        let address = line.trim().strip_prefix("serving on ").with_context(|| format!("praxis serve said {line:?}"))?.to_string();
        Ok(Self { child, address })
    }
}

impl Drop for Server {
    /// However the bench ends (a verdict or an error), the server stops its runs and exits:
    /// SIGINT, then SIGKILL after 30 s.
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_some() {
            return;
        }
        signal(self.child.id(), libc::SIGINT);
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.child.try_wait().ok().flatten().is_none() {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn signal(pid: u32, signal: libc::c_int) {
    // SAFETY: kill(2) on a process of the bench's own run; a pid that is gone is ESRCH.
    unsafe { libc::kill(pid as libc::pid_t, signal) };
}

/// Polls `condition` every 50 ms until it gives a value or `timeout` passes.
async fn poll<T>(what: &str, timeout: Duration, mut condition: impl AsyncFnMut() -> Option<T>) -> anyhow::Result<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(value) = condition().await {
            return Ok(value);
        }
        if Instant::now() > deadline {
            bail!("timed out after {timeout:?} waiting for {what}");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn get(client: &mut Client, run_id: &str) -> anyhow::Result<RunStatus> {
    Ok(client.get_run(GetRunRequest { run_id: run_id.into() }).await.map_err(|s| anyhow::anyhow!("GetRun: {}", s.message()))?.into_inner())
}

/// Waits for the run's next epoch after `epoch` (the run running); returns its number.
async fn next_epoch(client: &mut Client, run_id: &str, epoch: u32) -> anyhow::Result<u32> {
    let mut last_error = String::new();
    poll(&format!("an epoch after {epoch}"), RECOVERY_TIMEOUT, async || match get(client, run_id).await {
        Ok(status) if status.state == RunState::Failed as i32 => {
            last_error = status.error;
            None
        }
        Ok(status) => (status.epoch > epoch).then_some(status.epoch),
        Err(_) => None,
    })
    .await
    .with_context(|| format!("the run did not recover (last error: {last_error:?})"))
}

/// Waits until no process of the run is left, SIGKILLing stragglers after 30 s (a process
/// that needed that is an orphan the coordinator left).
async fn wait_for_no_processes(run_dir: &Path, orphans: &mut u64) -> anyhow::Result<()> {
    if poll("the run's processes to exit", Duration::from_secs(30), async || processes_naming(run_dir).is_empty().then_some(()))
        .await
        .is_err()
    {
        for pid in processes_naming(run_dir) {
            *orphans += 1;
            signal(pid, libc::SIGKILL);
        }
    }
    Ok(())
}

async fn resume(client: &mut Client, run_dir: &str) -> anyhow::Result<()> {
    client
        .resume_run(ResumeRunRequest { run_dir: run_dir.into(), actors: 0 })
        .await
        .map_err(|s| anyhow::anyhow!("ResumeRun: {}", s.message()))?;
    Ok(())
}

/// What metrics.csv says: (epochs completed, missing, duplicated, wrong-version segments,
/// epochs whose steps do not add up).
fn audit_metrics(run_dir: &Path) -> anyhow::Result<(u32, u64, u64, u64, u64)> {
    let text = std::fs::read_to_string(run_dir.join("metrics.csv")).context("reading metrics.csv")?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().context("metrics.csv is empty")?.split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).with_context(|| format!("metrics.csv has no {name} column"));
    let (epoch_c, total_c, steps_c, reported_c, wrong_c) = (
        column("epoch")?,
        column("total_env_steps")?,
        column("env_steps")?,
        column("actor_reported_steps")?,
        column("wire/wrong_version_accepted")?,
    );
    let mut seen: BTreeMap<u32, u32> = BTreeMap::new();
    let (mut wrong, mut mismatched, mut previous_total) = (0u64, 0u64, 0u64);
    for (row, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let number = |c: usize| -> anyhow::Result<f64> {
            fields
                .get(c)
                .and_then(|v| v.parse().ok())
                .with_context(|| format!("metrics.csv row {}: column {} = {:?}", row + 1, header[c], fields.get(c)))
        };
        let epoch = number(epoch_c)? as u32;
        *seen.entry(epoch).or_default() += 1;
        wrong += number(wrong_c)? as u64;
        let (total, steps, reported) = (number(total_c)? as u64, number(steps_c)? as u64, number(reported_c)? as u64);
        if steps < reported || total != previous_total + steps {
            mismatched += 1;
        }
        previous_total = total;
    }
    let last = seen.keys().next_back().copied().unwrap_or(0);
    let missing = (1..=last).filter(|e| !seen.contains_key(e)).count() as u64;
    let duplicated = seen.values().map(|&n| u64::from(n.saturating_sub(1))).sum();
    Ok((seen.len() as u32, missing, duplicated, wrong, mismatched))
}

pub fn chaos(args: ChaosArgs) -> anyhow::Result<()> {
    let algo = args.algo.unwrap_or(Algo::default_for(args.task));
    if args.actors == 0 || args.max_actors < args.actors.max(2) {
        bail!("--actors {} --max-actors {}: need 1 <= actors <= max_actors and max_actors >= 2", args.actors, args.max_actors);
    }
    if !(args.minutes > 0.0 && args.minutes.is_finite()) {
        bail!("--minutes {}: must be positive", args.minutes);
    }
    if let Some(n) = args.faults.filter(|&n| n < KINDS.len() as u64) {
        bail!("--faults {n}: must be at least {}, one of each kind", KINDS.len());
    }
    let spec = RunSpec { task: args.task.to_string(), algo: algo.to_string(), ..Default::default() };
    let skills = if praxis_coordinator::spec::needs_skills(&spec) {
        crate::pretrain::skills_for(args.task, args.skills.as_deref(), algo)?
    } else {
        String::new()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(run(args, algo, skills))
}

/// A chaos run in progress: its coordinator (restarted when a fault kills it), a client of
/// it, the run, and what recovering from the faults left behind.
struct Chaos {
    runs_root: PathBuf,
    skills_root: PathBuf,
    server: Server,
    client: Client,
    run_id: String,
    run_dir: PathBuf,
    actors: u32,
    orphans: u64,
}

/// What the faults of a chaos run were and cost: each kind's count and the seconds from
/// each one to the next finished epoch.
#[derive(Default)]
struct Tally {
    faults: BTreeMap<&'static str, u64>,
    lost: BTreeMap<&'static str, Vec<f64>>,
}

async fn run(args: ChaosArgs, algo: Algo, skills: String) -> anyhow::Result<()> {
    let mut chaos = Chaos::start(&args, algo, skills).await?;
    let tally = chaos.inject_faults(&args).await?;
    chaos.stop().await?;
    let Chaos { runs_root, run_id, run_dir, orphans, server, .. } = chaos;
    drop(server);
    tokio::time::sleep(Duration::from_millis(200)).await;
    let orphans = orphans + processes_naming(&run_dir).len() as u64;
    let shm_left = praxis_proto::services::all_run_files(&run_id).len() as u64;
    let (epochs_completed, epochs_missing, epochs_duplicated, wrong_version_accepted, steps_mismatch_epochs) = audit_metrics(&run_dir)?;
    let mean = |v: &Vec<f64>| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let seconds_to_next_epoch: BTreeMap<&str, f64> = tally.lost.iter().map(|(k, v)| (*k, (mean(v) * 100.0).round() / 100.0)).collect();
    let ok = [epochs_missing, epochs_duplicated, wrong_version_accepted, steps_mismatch_epochs, shm_left, orphans].iter().all(|&v| v == 0);
    println!(
        "{}",
        json!({
            "bench": "chaos",
            "task": args.task.to_string(),
            "algo": algo.to_string(),
            "minutes": args.minutes,
            "seed": args.seed,
            "faults": tally.faults,
            "epochs_completed": epochs_completed,
            "epochs_missing": epochs_missing,
            "epochs_duplicated": epochs_duplicated,
            "wrong_version_accepted": wrong_version_accepted,
            "steps_mismatch_epochs": steps_mismatch_epochs,
            "shm_left": shm_left,
            "orphans": orphans,
            "seconds_to_next_epoch": seconds_to_next_epoch,
            "machine": crate::machine::machine(),
            "ok": ok,
        })
    );
    if !ok {
        bail!("the chaos run lost something (see the JSON line)");
    }
    let _ = std::fs::remove_dir_all(&runs_root);
    Ok(())
}

impl Chaos {
    /// Starts a coordinator on a fresh runs root and the run on it, with the skills file
    /// (if any) served from its own folder.
    async fn start(args: &ChaosArgs, algo: Algo, skills: String) -> anyhow::Result<Self> {
        let runs_root = std::env::temp_dir().join(format!("praxis-chaos-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&runs_root);
        std::fs::create_dir_all(&runs_root)?;
        let mut spec = RunSpec { skills, ..Default::default() };
        let skills_root = crate::client::skills_root_of(&mut spec)?;
        let skills = spec.skills;
        let server = Server::start(&runs_root, &skills_root)?;
        let mut client = connect(&server.address).await?;
        let run_id = format!("chaos-{}-{}", args.seed, std::process::id());
        let spec = RunSpec {
            task: args.task.to_string(),
            algo: algo.to_string(),
            variant: if algo.is_hierarchical() { "downstream".into() } else { String::new() },
            skills,
            actors: args.actors,
            epochs: 1_000_000,
            steps_per_epoch: args.steps_per_epoch,
            seed: Some(args.seed),
            actor_patience_s: 2.0,
            run_id: run_id.clone(),
            ..Default::default()
        };
        let status = client
            .start_run(StartRunRequest { spec: Some(spec) })
            .await
            .map_err(|s| anyhow::anyhow!("StartRun: {}", s.message()))?
            .into_inner();
        println!("praxis bench chaos: {} / {algo}, {} min, seed {}, run {}", args.task, args.minutes, args.seed, status.run_dir);
        let run_dir = PathBuf::from(&status.run_dir);
        Ok(Self { runs_root, skills_root, server, client, run_id, run_dir, actors: args.actors, orphans: 0 })
    }

    /// Injects faults until `--faults` of them (one of each kind first) or `--minutes`
    /// pass, each followed by the next finished epoch.
    async fn inject_faults(&mut self, args: &ChaosArgs) -> anyhow::Result<Tally> {
        let mut epoch = next_epoch(&mut self.client, &self.run_id, 0).await?;
        let mut rng = Rng::stream(args.seed, 0x4348_414f, 0);
        let mut first_round: Vec<usize> = (0..KINDS.len()).collect();
        rng.shuffle(&mut first_round);
        // One of each kind first; a kind that cannot be injected right now (no live actor)
        // stays at the front until it is.
        let mut first_round = std::collections::VecDeque::from(first_round);
        let mut tally = Tally { faults: KINDS.iter().map(|k| (*k, 0)).collect(), ..Tally::default() };
        let deadline = Instant::now() + Duration::from_secs_f64(args.minutes * 60.0);
        let mut n = 0u64;
        while args.faults.is_none_or(|wanted| n < wanted) {
            if Instant::now() >= deadline {
                if let Some(wanted) = args.faults {
                    bail!("--minutes {} passed after {n} of --faults {wanted} ({:?})", args.minutes, tally.faults);
                }
                break;
            }
            tokio::time::sleep(Duration::from_secs_f64(rng.range(2.0, 5.0))).await;
            let kind = first_round.front().copied().unwrap_or_else(|| weighted_kind(&mut rng));
            let status = get(&mut self.client, &self.run_id).await?;
            if status.state != RunState::Running as i32 {
                let events = status.events.iter().rev().take(8).rev().cloned().collect::<Vec<_>>().join("\n  ");
                bail!("the run is {:?} after {n} faults ({:?}): {}\nlast events:\n  {events}", status.state(), tally.faults, status.error);
            }
            epoch = epoch.max(status.epoch);
            let at = Instant::now();
            if !self.inject(KINDS[kind], &status, &mut rng, args.max_actors).await? {
                continue;
            }
            if first_round.front() == Some(&kind) {
                first_round.pop_front();
            }
            n += 1;
            *tally.faults.get_mut(KINDS[kind]).expect("a known kind") += 1;
            epoch = next_epoch(&mut self.client, &self.run_id, epoch)
                .await
                .with_context(|| format!("after {} at epoch {epoch}", KINDS[kind]))?;
            tally.lost.entry(KINDS[kind]).or_default().push(at.elapsed().as_secs_f64());
        }
        Ok(tally)
    }

    /// Injects one fault of `kind` into the run as `status` shows it, and waits for what
    /// recovering from it needs; `false` when it cannot be injected now (no live actor).
    async fn inject(&mut self, kind: &str, status: &RunStatus, rng: &mut Rng, max_actors: u32) -> anyhow::Result<bool> {
        let live: Vec<(u32, u32)> = status.processes.iter().filter(|p| p.role == "actor" && p.alive).map(|p| (p.actor_id, p.pid)).collect();
        let learner = status.processes.iter().find(|p| p.role == "learner").map(|p| p.pid);
        let run_id = self.run_id.clone();
        match kind {
            "kill_actor" | "stall_actor" if live.is_empty() => return Ok(false),
            "kill_actor" => signal(live[(rng.next_u64() % live.len() as u64) as usize].1, libc::SIGKILL),
            "stall_actor" => {
                let (actor_id, pid) = live[(rng.next_u64() % live.len() as u64) as usize];
                signal(pid, libc::SIGSTOP);
                let events = status.events.len();
                let client = &mut self.client;
                let stalled = poll(&format!("actor {actor_id} reported stalled and killed"), RECOVERY_TIMEOUT, async || {
                    let s = get(client, &run_id).await.ok()?;
                    let reported = s.events.iter().skip(events).any(|e| e.contains(&format!("waiting on actor {actor_id} ")));
                    let gone = !Path::new(&format!("/proc/{pid}")).exists()
                        || std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|st| st.contains(") Z "));
                    (reported && gone).then_some(())
                })
                .await;
                signal(pid, libc::SIGCONT);
                stalled?;
            }
            "scale" => {
                let to = loop {
                    let to = 1 + (rng.next_u64() % u64::from(max_actors)) as u32;
                    if to != self.actors {
                        break to;
                    }
                };
                self.client
                    .scale_actors(ScaleActorsRequest { run_id: run_id.clone(), actors: to, host: String::new() })
                    .await
                    .map_err(|s| anyhow::anyhow!("ScaleActors {to}: {}", s.message()))?;
                self.actors = to;
            }
            "kill_learner" => {
                signal(learner.context("the run has no learner")?, libc::SIGKILL);
                let client = &mut self.client;
                poll("the run to fail", RECOVERY_TIMEOUT, async || {
                    get(client, &run_id).await.ok().filter(|s| s.state != RunState::Running as i32).map(|_| ())
                })
                .await?;
                wait_for_no_processes(&self.run_dir, &mut self.orphans).await?;
                resume(&mut self.client, &status.run_dir).await?;
            }
            "kill_coordinator" => {
                signal(self.server.child.id(), libc::SIGKILL);
                let _ = self.server.child.wait();
                wait_for_no_processes(&self.run_dir, &mut self.orphans).await?;
                let killed = std::mem::replace(&mut self.server, Server::start(&self.runs_root, &self.skills_root)?);
                drop(killed);
                self.client = connect(&self.server.address).await?;
                resume(&mut self.client, &status.run_dir).await?;
            }
            _ => unreachable!("every kind is handled"),
        }
        Ok(true)
    }

    /// Stops the run and waits for it to end.
    async fn stop(&mut self) -> anyhow::Result<()> {
        let run_id = self.run_id.clone();
        let stopped = self
            .client
            .stop_run(StopRunRequest { run_id: run_id.clone() })
            .await
            .map_err(|s| anyhow::anyhow!("StopRun: {}", s.message()))?;
        drop(stopped);
        let client = &mut self.client;
        poll("the run to stop", RECOVERY_TIMEOUT, async || {
            get(client, &run_id).await.ok().filter(|s| s.state != RunState::Running as i32).map(|_| ())
        })
        .await?;
        Ok(())
    }
}

/// A kind drawn by its weight (after the first round).
fn weighted_kind(rng: &mut Rng) -> usize {
    let mut pick = rng.next_u64() % WEIGHTS.iter().sum::<u64>();
    WEIGHTS
        .iter()
        .position(|&w| {
            if pick < w {
                true
            } else {
                pick -= w;
                false
            }
        })
        .expect("a weight is picked")
}
