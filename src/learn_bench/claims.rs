//! The HiPPO paper's claims of learning from scratch (its Section 5.1: Figs. 2 and 3, and
//! appendix D's "learns faster initially"), judged from a Gather benchmark's records and
//! written beside its table (`claims-<task>.md`), so the verdicts are the records' and
//! nobody's prose.
//!
//! The rule, fixed before any run of these arms was made: a comparison "a above b" on a
//! measure takes each arm's per-seed values; it is **apart** when a's mean less its
//! half-range over seeds exceeds b's mean plus b's, **above** when only a's mean exceeds
//! b's. A claim **holds** when every one of its comparisons is apart, **holds in part**
//! when at least one is above or apart, and **does not hold** otherwise. It is
//! **pending** while one of its arms has fewer seeds than [`PAPER_SEEDS`] (or than the
//! folder's most, if more).
//!
//! The measures: `final`, each run's mean return over its last 3 epochs with a return;
//! `area`, its mean return over all epochs with one, the area under its learning curve at
//! equal env steps (what "learns faster" compares). An epoch in which no episode ended (a
//! Gather episode is thousands of steps) has no return; a run with none is left out.
//!
//! Table 1's claim (appendix D: random period "is able to outperform HiPPO with fixed
//! period on 6 out of 8" changes "in terms of the percent change in policy performance
//! between the training environment and test environment") is judged from `praxis bench
//! transfer`'s records in [`TABLE1_DIR`] beside the runs: per change, each seed's percent
//! change of its mean return; random p outperforms fixed p on a change when its standing
//! there is above or apart. The claim holds when it does on at least three quarters of the
//! robot's changes (the paper's 6 of 8), in part when on at least one, and does not hold
//! otherwise; a seed whose return on the training setting is not positive has no percent
//! change and is left out of it, named.
//!
//! Only the paper's arms are judged: a run whose config lacks one of the settings that
//! make its arm the paper's ([`paper_arm`]) is left out, named, and its claims stay pending.

use super::*;

/// The arms, as `deploy/specs/hippo_gather/` names them (`bench learn --algos @<file>`).
pub const RANDOM_P: &str = "hippo_random_p";
pub const FIXED_P: &str = "hippo_fixed_p";
pub const NO_SKILL_BASELINE: &str = "hippo_no_skill_baseline";
pub const PPO: &str = "ppo";
pub const ACTION_REPEAT: &str = "ppo_action_repeat";
/// Seeds per arm before a claim is judged: the paper's "All runs used three random seeds".
pub const PAPER_SEEDS: usize = 3;

/// What a comparison compares of each run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    Final,
    Area,
}

impl Measure {
    fn name(self) -> &'static str {
        match self {
            Self::Final => "final",
            Self::Area => "area",
        }
    }

    /// One run's value (its epochs' mean returns, in order).
    pub fn of(self, returns: &[f64]) -> f64 {
        match self {
            Self::Final => {
                let last = &returns[returns.len().saturating_sub(3)..];
                last.iter().sum::<f64>() / last.len().max(1) as f64
            }
            Self::Area => returns.iter().sum::<f64>() / returns.len().max(1) as f64,
        }
    }
}

/// How one arm's values stand against another's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Standing {
    /// The seeds' ranges (mean ± half-range) do not overlap, a's above.
    Apart,
    /// a's mean above b's, the ranges overlapping.
    Above,
    /// a's mean not above b's.
    NotAbove,
}

impl Standing {
    /// As the claims pages print it.
    pub fn word(self) -> &'static str {
        match self {
            Self::Apart => "apart",
            Self::Above => "above",
            Self::NotAbove => "not above",
        }
    }
}

/// [`Standing`] of per-seed values `a` against `b` (each non-empty).
pub fn standing(a: &[f64], b: &[f64]) -> Standing {
    let ((ma, sa), (mb, sb)) = (mean_spread(a), mean_spread(b));
    if ma - sa > mb + sb {
        Standing::Apart
    } else if ma > mb {
        Standing::Above
    } else {
        Standing::NotAbove
    }
}

/// A claim's verdict by the rule of this module.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    Holds,
    HoldsInPart,
    DoesNotHold,
    /// Some arm lacks runs: what is missing.
    Pending(String),
}

impl Verdict {
    /// The claim's verdict from its comparisons' standings.
    pub fn of(standings: &[Standing]) -> Self {
        if !standings.is_empty() && standings.iter().all(|s| *s == Standing::Apart) {
            Self::Holds
        } else if standings.iter().any(|s| *s != Standing::NotAbove) {
            Self::HoldsInPart
        } else {
            Self::DoesNotHold
        }
    }

    /// As the claims pages print it.
    pub fn text(&self) -> String {
        match self {
            Self::Holds => "holds".into(),
            Self::HoldsInPart => "holds in part".into(),
            Self::DoesNotHold => "does not hold".into(),
            Self::Pending(missing) => format!("pending ({missing})"),
        }
    }
}

/// One of the paper's claims: its words, where it says them, and the comparisons (a above
/// b on a measure) it makes.
pub struct Claim {
    /// The paper's words, quoted.
    pub words: &'static str,
    /// Where the paper says them.
    pub source: &'static str,
    /// (a, b, measure): a's runs above b's on the measure.
    pub comparisons: &'static [(&'static str, &'static str, Measure)],
}

/// Whether a run's config is the paper's arm `label` (`deploy/specs/hippo_gather/`'s
/// settings of the paper's appendix); `Err` names what differs.
pub fn paper_arm(label: &str, c: &praxis_proto::config::RunConfig) -> Result<(), String> {
    let mut wrong = Vec::new();
    let mut want = |what: &str, ok: bool| {
        if !ok {
            wrong.push(what.to_string());
        }
    };
    match label {
        RANDOM_P | FIXED_P | NO_SKILL_BASELINE => {
            let h = &c.hippo;
            want("algo hippo", c.algo.info().family == praxis_proto::registry::Family::Hippo);
            want("6 latents from scratch", h.latents == 6);
            want("lr 3e-3, clip 0.1, γ 0.999", (h.learning_rate, h.clip, h.gamma) == (0.003, 0.1, 0.999));
            want("10 full-batch steps", (h.update_epochs, h.minibatches) == (10, 1));
            want("2×32 manager, 2×64 skills, 2×32 baselines", (h.manager_hidden, h.skill_hidden, h.baseline_hidden) == (32, 64, 32));
            if label == FIXED_P {
                want("p = 10", !h.random_period && h.period == 10);
            } else {
                want("p ~ Uniform{5..15}", h.random_period && (h.min_period, h.max_period) == (5, 15));
            }
            want("the skill baseline as the arm has it", h.skill_baseline == (label != NO_SKILL_BASELINE));
        }
        PPO | ACTION_REPEAT => {
            let p = &c.ppo;
            // Flat PPO: the flat algo that learns from its own env steps by `[ppo]`.
            let info = c.algo.info();
            let flat_ppo = info.family == praxis_proto::registry::Family::Flat
                && info.learns_from == praxis_proto::registry::LearnsFrom::EnvSteps
                && info.sections == ["ppo"];
            want("algo ppo", flat_ppo);
            want("lr 3e-3, clip 0.1, γ 0.999", (p.learning_rate, p.clip, p.gamma) == (0.003, 0.1, 0.999));
            want("10 full-batch steps", (p.update_epochs, p.minibatches) == (10, 1));
            want("a (256, 64) policy and a 2×32 value MLP", c.flat_widths() == ([256, 64], 32));
            want("action repeat as the arm has it", c.env.repeat() == if label == ACTION_REPEAT { 10 } else { 1 });
        }
        _ => want("an arm of this page", false),
    }
    if wrong.is_empty() { Ok(()) } else { Err(wrong.join(", ")) }
}

/// The folder of Table 1's `praxis bench transfer` (`--from-runs` of this folder's runs)
/// inside a Gather benchmark's folder: `transfer.jsonl`, one record per run.
pub const TABLE1_DIR: &str = "table1";

/// Table 1's four changes, as `praxis bench transfer` names its columns.
pub const TABLE1_CHANGES: &[&str] = &["robot mass ×1.5", "joint damping ×1.5", "robot inertia ×1.5 (ant ×1.3)", "friction ×1.5"];

/// One run's record of `praxis bench transfer` (the fields this page reads).
#[derive(Debug, Clone, serde::Deserialize)]
pub struct TransferRecord {
    pub task: String,
    pub arm: String,
    pub seed: u64,
    pub source_success: f64,
    pub changed_success: BTreeMap<String, Option<f64>>,
}

/// The largest record file (`transfer.jsonl`, `with_without.jsonl`) the claims pages read.
pub const MAX_RECORD_BYTES: u64 = 16 << 20;

/// The records of `transfer.jsonl` (none when the file is absent): [`read_jsonl`].
pub fn read_transfer(path: &Path) -> anyhow::Result<Vec<TransferRecord>> {
    read_jsonl(path)
}

/// One record per line of the JSON-lines file `path` (none when the file is absent); a
/// line that does not parse is an error naming its number, as is a file past
/// [`MAX_RECORD_BYTES`].
pub fn read_jsonl<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<Vec<T>> {
    let size = match std::fs::metadata(path) {
        Ok(meta) => meta.len(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| path.display().to_string()),
    };
    if size > MAX_RECORD_BYTES {
        bail!("{}: {size} bytes, more than the {MAX_RECORD_BYTES} a record file may hold", path.display());
    }
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| serde_json::from_str(l).with_context(|| format!("{} line {}", path.display(), n + 1)))
        .collect()
}

/// Table 1's changes that `task`'s robot has (the snake touches nothing: no friction).
pub fn table1_changes(task: Task) -> Vec<&'static str> {
    let changed = transfer::perturbed(task, &praxis_proto::config::EnvConfig::default());
    let first = changed.len() - TABLE1_CHANGES.len();
    TABLE1_CHANGES.iter().zip(&changed[first..]).filter(|(_, c)| c.is_some()).map(|(name, _)| *name).collect()
}

/// Table 1's row of the claims page of `task`, from its transfer records of the runs the
/// page judges (`judged`: (arm, seed) of the paper's arms; records of any other run are
/// left out, named).
pub fn robustness_row(task: Task, records: &[TransferRecord], judged: &BTreeSet<(String, u64)>) -> String {
    let mut left_out = BTreeSet::new();
    let mut of_arm = |arm: &str| -> Vec<&TransferRecord> {
        let mut seen = BTreeSet::new();
        records
            .iter()
            .filter(|r| r.task == task.to_string() && r.arm == arm)
            .filter(|r| {
                let ok = judged.contains(&(r.arm.clone(), r.seed));
                if !ok {
                    left_out.insert(format!("{} seed {} (not a judged run of this folder)", r.arm, r.seed));
                }
                // One record per seed: the first.
                ok && seen.insert(r.seed)
            })
            .collect()
    };
    let (random, fixed) = (of_arm(RANDOM_P), of_arm(FIXED_P));
    let changes = table1_changes(task);
    let (mut lines, mut better) = (Vec::new(), 0usize);
    for &change in &changes {
        // Per seed: 100 · (changed − trained) / trained, where the change was evaluated and
        // the trained return is positive.
        let percent = |runs: &[&TransferRecord], left_out: &mut BTreeSet<String>| -> Vec<f64> {
            runs.iter()
                .filter_map(|r| {
                    let changed = r.changed_success.get(change).copied().flatten()?;
                    if r.source_success <= 0.0 {
                        left_out.insert(format!("{} seed {} (trained return {:.2})", r.arm, r.seed, r.source_success));
                        return None;
                    }
                    Some(100.0 * (changed - r.source_success) / r.source_success)
                })
                .collect()
        };
        let (a, b) = (percent(&random, &mut left_out), percent(&fixed, &mut left_out));
        if a.is_empty() || b.is_empty() {
            // Not evaluated for one arm: not ahead.
            lines.push(format!("{change}: not evaluated for both arms: not above"));
            continue;
        }
        let s = standing(&a, &b);
        better += usize::from(s != Standing::NotAbove);
        let ((ma, sa), (mb, sb)) = (mean_spread(&a), mean_spread(&b));
        lines.push(format!("{change}: {RANDOM_P} {ma:+.0} ± {sa:.0} % against {FIXED_P} {mb:+.0} ± {sb:.0} %: {}", s.word()));
    }
    let missing: Vec<String> = [(RANDOM_P, random.len()), (FIXED_P, fixed.len())]
        .into_iter()
        .filter(|&(_, have)| have < PAPER_SEEDS)
        .map(|(arm, have)| format!("{arm}: {have} of {PAPER_SEEDS} seeds in {TABLE1_DIR}/transfer.jsonl"))
        .collect();
    let verdict = if !missing.is_empty() {
        Verdict::Pending(missing.join("; "))
    } else if !changes.is_empty() && 4 * better >= 3 * changes.len() {
        Verdict::Holds
    } else if better > 0 {
        Verdict::HoldsInPart
    } else {
        Verdict::DoesNotHold
    };
    lines.push(format!("random p ahead on {better} of the robot's {} changes", changes.len()));
    if !left_out.is_empty() {
        lines.push(format!("left out: {}", left_out.into_iter().collect::<Vec<_>>().join(", ")));
    }
    format!(
        "| {} | {} | {} | {} |\n",
        "[random period] is able to outperform HiPPO with fixed period on 6 out of 8 related tasks (percent change between the training and test environment)",
        "appendix D, Table 1",
        lines.join("<br>"),
        verdict.text()
    )
}

/// The claims this page judges, in the paper's order.
pub const CLAIMS: &[Claim] = &[
    Claim {
        words: "training from scratch with HiPPO leads [to] faster learning … than flat PPO",
        source: "Section 5.1, Fig. 2",
        comparisons: &[(RANDOM_P, PPO, Measure::Area), (FIXED_P, PPO, Measure::Area)],
    },
    Claim {
        words: "… and better performance than flat PPO",
        source: "Section 5.1, Fig. 2",
        comparisons: &[(RANDOM_P, PPO, Measure::Final), (FIXED_P, PPO, Measure::Final)],
    },
    Claim {
        words: "PPO with action repeat converges at a performance level well below our method",
        source: "Section 5.1, Fig. 2",
        comparisons: &[(RANDOM_P, ACTION_REPEAT, Measure::Final), (FIXED_P, ACTION_REPEAT, Measure::Final)],
    },
    Claim {
        words: "Figure 3 shows the effectiveness of using the presented baseline",
        source: "Section 5.1, Fig. 3",
        comparisons: &[(RANDOM_P, NO_SKILL_BASELINE, Measure::Area), (RANDOM_P, NO_SKILL_BASELINE, Measure::Final)],
    },
    Claim {
        words: "HiPPO with randomized period … learns faster initially on the original task",
        source: "appendix D",
        comparisons: &[(RANDOM_P, FIXED_P, Measure::Area)],
    },
];

/// The claims page of `task` from each arm's runs (per seed, the returns of its epochs
/// with one); `seeds` is the most runs any of the claims' arms recorded, and `left_out`
/// names the runs not judged and why.
pub fn page(task: Task, runs: &BTreeMap<String, Vec<Vec<f64>>>, seeds: usize, left_out: &[String]) -> String {
    let mut page = format!(
        "# The HiPPO paper's claims on {task}\n\nEach claim's comparisons, arm against arm: per-seed values, mean ± half-range over seeds. \
         `final` is a run's mean return over its last 3 epochs, `area` over all its epochs (the area under its learning curve at equal \
         env steps). A comparison is *apart* when the seeds' ranges do not overlap, *above* when only the mean is. A claim holds when \
         every comparison is apart, holds in part when one is above or apart, and does not hold otherwise (the rule was fixed before \
         the runs). Table 1's row compares each seed's percent change of its mean return under each of the robot's changes \
         (`{TABLE1_DIR}/transfer.jsonl`, from `praxis bench transfer`): it holds when random p is above or apart on at least three \
         quarters of them (the paper's 6 of 8), in part on at least one.\n\n| claim | where | comparison | verdict |\n|---|---|---|---|\n"
    );
    for claim in CLAIMS {
        let missing: Vec<String> = claim
            .comparisons
            .iter()
            .flat_map(|(a, b, _)| [*a, *b])
            .collect::<BTreeSet<_>>()
            .into_iter()
            .filter_map(|arm| {
                let have = runs.get(arm).map_or(0, Vec::len);
                (have < seeds.max(1)).then(|| format!("{arm}: {have} of {} seeds", seeds.max(1)))
            })
            .collect();
        let mut lines = Vec::new();
        let mut standings = Vec::new();
        for &(a, b, measure) in claim.comparisons {
            let values = |arm: &str| runs.get(arm).map(|r| r.iter().map(|run| measure.of(run)).collect::<Vec<f64>>()).unwrap_or_default();
            let (va, vb) = (values(a), values(b));
            if va.is_empty() || vb.is_empty() {
                lines.push(format!("{a} above {b} ({}): not run", measure.name()));
                continue;
            }
            let s = standing(&va, &vb);
            standings.push(s);
            let ((ma, sa), (mb, sb)) = (mean_spread(&va), mean_spread(&vb));
            lines.push(format!("{a} {ma:.2} ± {sa:.2} against {b} {mb:.2} ± {sb:.2} ({}): {}", measure.name(), s.word()));
        }
        let verdict = if missing.is_empty() { Verdict::of(&standings) } else { Verdict::Pending(missing.join("; ")) };
        page.push_str(&format!("| {} | {} | {} | {} |\n", claim.words, claim.source, lines.join("<br>"), verdict.text()));
    }
    if !left_out.is_empty() {
        page.push_str(&format!("\nLeft out: {}.\n", left_out.join("; ")));
    }
    page
}

/// Writes `claims-<task>.md` in `out` from the benchmark's runs of `task`, where any of the
/// claims' arms ran.
pub fn write(out: &Path, task: Task, outcome: &Outcome) -> anyhow::Result<()> {
    let arms = [RANDOM_P, FIXED_P, NO_SKILL_BASELINE, PPO, ACTION_REPEAT];
    let (mut runs, mut left_out, mut seeds, mut judged) = (BTreeMap::new(), Vec::new(), 0, BTreeSet::new());
    for arm in arms {
        let key = (task, arm.to_string());
        let Some(arm_runs) = outcome.runs.get(&key) else { continue };
        seeds = seeds.max(arm_runs.len());
        let configs = outcome.configs.get(&key).map_or(&[][..], Vec::as_slice);
        let mut kept: Vec<Vec<f64>> = Vec::new();
        for (n, run) in arm_runs.iter().enumerate() {
            if let Some(Ok(())) = configs.get(n).and_then(Option::as_ref).map(|c| paper_arm(arm, c)) {
                judged.insert((arm.to_string(), configs[n].as_ref().map_or(0, |c| c.seed)));
            }
            let seed = configs.get(n).and_then(Option::as_ref).map_or_else(|| "?".to_string(), |c| c.seed.to_string());
            match configs.get(n).and_then(Option::as_ref).map(|c| paper_arm(arm, c)) {
                Some(Ok(())) => {}
                Some(Err(differs)) => {
                    left_out.push(format!("{arm} seed {seed}, not the paper's arm ({differs})"));
                    continue;
                }
                None => {
                    left_out.push(format!("{arm} run {n}, its config.toml does not load"));
                    continue;
                }
            }
            // An epoch in which no episode ended has no return (Gather's episodes are long).
            let returns: Vec<f64> = run.iter().filter(|e| e.episodes > 0).map(|e| e.episodic_return).collect();
            if returns.is_empty() {
                left_out.push(format!("{arm} seed {seed}, no episode ended"));
            } else {
                kept.push(returns);
            }
        }
        runs.insert(arm.to_string(), kept);
    }
    if seeds == 0 {
        return Ok(());
    }
    let seeds = seeds.max(PAPER_SEEDS);
    let path = out.join(format!("claims-{task}.md"));
    let mut text = page(task, &runs, seeds, &left_out);
    let transfer = read_transfer(&outcome.folder.join(TABLE1_DIR).join("transfer.jsonl"))?;
    // Table 1's row goes under the table, before any "Left out" note.
    let at = text.find("\nLeft out: ").unwrap_or(text.len());
    text.insert_str(at, &robustness_row(task, &transfer, &judged));
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    println!("claims: {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standings_and_verdicts_follow_the_rule_written_out() {
        assert_eq!(standing(&[3.0, 4.0, 5.0], &[1.0, 1.5, 2.0]), Standing::Apart, "3 − 1 > 1.5 + 0.5");
        assert_eq!(standing(&[2.0, 3.0, 4.0], &[1.0, 1.5, 2.0]), Standing::Above, "means 3 > 1.5, ranges touch");
        assert_eq!(standing(&[1.0], &[1.0]), Standing::NotAbove);
        assert_eq!(Verdict::of(&[Standing::Apart, Standing::Apart]), Verdict::Holds);
        assert_eq!(Verdict::of(&[Standing::Apart, Standing::NotAbove]), Verdict::HoldsInPart);
        assert_eq!(Verdict::of(&[Standing::Above]), Verdict::HoldsInPart);
        assert_eq!(Verdict::of(&[Standing::NotAbove, Standing::NotAbove]), Verdict::DoesNotHold);
        assert_eq!((Measure::Final.of(&[0.0, 1.0, 2.0, 3.0, 4.0]), Measure::Area.of(&[0.0, 1.0, 2.0, 3.0, 4.0])), (3.0, 2.0));
    }

    /// A page of made-up runs: each claim's verdict follows from its numbers, and an arm
    /// with fewer seeds leaves its claims pending.
    #[test]
    fn the_page_judges_each_claim_from_the_runs_and_waits_for_missing_seeds() {
        let curve = |level: f64| vec![0.0, level / 2.0, level, level, level];
        let runs: BTreeMap<String, Vec<Vec<f64>>> = [
            (RANDOM_P, vec![curve(4.0), curve(4.2), curve(3.8)]),
            (FIXED_P, vec![curve(2.0), curve(3.5), curve(1.0)]),
            (NO_SKILL_BASELINE, vec![curve(2.0), curve(2.1), curve(1.9)]),
            (PPO, vec![curve(1.0), curve(1.1), curve(0.9)]),
            (ACTION_REPEAT, vec![curve(0.5)]),
        ]
        .into_iter()
        .map(|(arm, runs)| (arm.to_string(), runs))
        .collect();
        let page = page(Task::SnakeGather, &runs, 3, &[]);
        let verdict = |words: &str| {
            let row = page.lines().find(|l| l.starts_with(&format!("| {words}"))).unwrap_or_else(|| panic!("{page}"));
            row.rsplit('|').nth(1).unwrap().trim().to_string()
        };
        // Random p is apart from PPO; fixed p's seeds spread over PPO's mean: in part.
        assert_eq!(verdict("training from scratch"), "holds in part", "{page}");
        assert_eq!(verdict("… and better"), "holds in part");
        assert_eq!(verdict("Figure 3"), "holds", "{page}");
        assert!(verdict("PPO with action repeat").starts_with("pending (ppo_action_repeat: 1 of 3 seeds"), "{page}");
        assert!(page.contains("hippo_random_p 4.00 ± 0.20 against ppo 1.00 ± 0.10 (final): apart"), "{page}");
        // Random p's area (2.80 ± 0.14) clears fixed p's range (1.52 ± 0.88): appendix D holds.
        assert_eq!(verdict("HiPPO with randomized period"), "holds", "{page}");
        let flat: BTreeMap<String, Vec<Vec<f64>>> = [(RANDOM_P, vec![curve(1.0)]), (FIXED_P, vec![curve(1.0)]), (PPO, vec![curve(2.0)])]
            .into_iter()
            .map(|(arm, runs)| (arm.to_string(), runs))
            .collect();
        let page = super::page(Task::SnakeGather, &flat, 1, &["ppo seed 9, not the paper's arm (algo ppo)".into()]);
        assert!(page.contains("Left out: ppo seed 9, not the paper's arm (algo ppo)."), "{page}");
        assert!(page.lines().any(|l| l.starts_with("| training from scratch") && l.ends_with("| does not hold |")), "{page}");
    }

    /// Table 1's row: percent changes per seed, random against fixed per change, over the
    /// robot's changes (the snake's three), a seed with nothing learned left out, a record
    /// of a run the page does not judge left out, and pending until both arms have three
    /// seeds (one record a seed).
    #[test]
    fn table1_judges_percent_changes_over_the_robots_changes_and_waits_for_seeds() {
        assert_eq!(table1_changes(Task::SnakeGather), &TABLE1_CHANGES[..3], "the snake has no friction change");
        assert_eq!(table1_changes(Task::AntGather), TABLE1_CHANGES);
        let record = |arm: &str, seed: u64, source: f64, mass: f64, damping: f64, inertia: Option<f64>| TransferRecord {
            task: "snake_gather".into(),
            arm: arm.into(),
            seed,
            source_success: source,
            changed_success: [
                (TABLE1_CHANGES[0], Some(mass)),
                (TABLE1_CHANGES[1], Some(damping)),
                (TABLE1_CHANGES[2], inertia),
                (TABLE1_CHANGES[3], None),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
        };
        let judged: BTreeSet<(String, u64)> =
            [RANDOM_P, FIXED_P].iter().flat_map(|arm| (1..=3).map(move |seed| (arm.to_string(), seed))).collect();
        let mut records = vec![
            // Random p loses 10 % under each change; fixed p 50 % under mass and damping, 0 % under inertia.
            record(RANDOM_P, 1, 2.0, 1.8, 1.8, Some(1.8)),
            record(RANDOM_P, 2, 4.0, 3.6, 3.6, Some(3.6)),
            record(RANDOM_P, 3, 1.0, 0.9, 0.9, Some(0.9)),
            record(FIXED_P, 1, 2.0, 1.0, 1.0, Some(2.0)),
            record(FIXED_P, 2, 2.0, 1.0, 1.0, Some(2.0)),
            record(FIXED_P, 2, 9.0, 9.0, 9.0, Some(9.0)),
            record(FIXED_P, 7, 2.0, 1.0, 1.0, Some(2.0)),
        ];
        let row = robustness_row(Task::SnakeGather, &records, &judged);
        assert!(
            row.trim_end().ends_with("| pending (hippo_fixed_p: 2 of 3 seeds in table1/transfer.jsonl) |"),
            "a seed twice counts once: {row}"
        );
        assert!(row.contains("hippo_fixed_p seed 7 (not a judged run of this folder)"), "{row}");
        records.push(record(FIXED_P, 3, 0.0, 0.0, 0.0, Some(0.0)));
        let row = robustness_row(Task::SnakeGather, &records, &judged);
        assert!(row.contains("robot mass ×1.5: hippo_random_p -10 ± 0 % against hippo_fixed_p -50 ± 0 %: apart"), "{row}");
        assert!(row.contains("robot inertia ×1.5 (ant ×1.3): hippo_random_p -10 ± 0 % against hippo_fixed_p +0 ± 0 %: not above"), "{row}");
        assert!(
            row.contains("random p ahead on 2 of the robot's 3 changes") && row.contains("hippo_fixed_p seed 3 (trained return 0.00)"),
            "{row}"
        );
        assert!(row.trim_end().ends_with("| holds in part |"), "2 of 3 is under three quarters: {row}");
        // Ahead on both changes evaluated, but the third was not: it counts as not ahead.
        let partial: Vec<TransferRecord> = records
            .iter()
            .filter(|r| r.seed != 7)
            .map(|r| {
                let mut r = r.clone();
                r.changed_success.insert(TABLE1_CHANGES[2].to_string(), None);
                r
            })
            .collect();
        let row = robustness_row(Task::SnakeGather, &partial, &judged);
        assert!(row.contains("not evaluated for both arms") && row.trim_end().ends_with("| holds in part |"), "{row}");
        records.retain(|r| r.arm != FIXED_P);
        records.extend((1..=3).map(|seed| record(FIXED_P, seed, 2.0, 1.0, 1.0, Some(1.0))));
        assert!(robustness_row(Task::SnakeGather, &records, &judged).trim_end().ends_with("| holds |"));
        let lines = "{\"task\":\"snake_gather\",\"arm\":\"ppo\",\"seed\":1,\"source_success\":0.5,\"changed_success\":{\"friction ×1.5\":null}}\n\nnot json\n";
        let path = std::env::temp_dir().join(format!("praxis-transfer-{}.jsonl", std::process::id()));
        std::fs::write(&path, lines).unwrap();
        let err = read_transfer(&path).unwrap_err();
        assert!(format!("{err:#}").contains("line 3"), "{err:#}");
        std::fs::remove_file(&path).unwrap();
        assert!(read_transfer(&path).unwrap().is_empty(), "no file, no records");
    }

    /// The committed spec files are the paper's arms by [`paper_arm`]; the built-in `ppo`
    /// and a spec file with another width are not, and say what differs.
    #[test]
    fn the_spec_files_are_the_papers_arms_and_the_built_in_ppo_is_not() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/specs/hippo_gather");
        let resolve = |file: &str, sets: &[String]| {
            let spec = crate::spec_file::load(Some(&root.join(format!("{file}.toml"))), sets).unwrap();
            praxis_coordinator::spec::resolve(&spec, Path::new("runs")).unwrap()
        };
        for arm in [RANDOM_P, FIXED_P, NO_SKILL_BASELINE, PPO, ACTION_REPEAT] {
            assert_eq!(paper_arm(arm, &resolve(arm, &[])), Ok(()), "{arm}");
        }
        assert!(paper_arm(FIXED_P, &resolve(RANDOM_P, &[])).unwrap_err().contains("p = 10"));
        let narrow = resolve(PPO, &["ppo.second_hidden=256".into()]);
        assert_eq!(paper_arm(PPO, &narrow), Err("a (256, 64) policy and a 2×32 value MLP".into()));
        let built_in = praxis_coordinator::spec::resolve(
            &praxis_proto::grpc::RunSpec { task: "snake_gather".into(), algo: "ppo".into(), ..Default::default() },
            Path::new("runs"),
        )
        .unwrap();
        assert!(paper_arm(PPO, &built_in).unwrap_err().contains("lr 3e-3"));
    }
}
