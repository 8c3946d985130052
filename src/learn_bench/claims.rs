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
//! **pending** while one of its arms has fewer seeds than the folder's most.
//!
//! The measures: `final`, each run's mean return over its last 3 epochs (the tables'
//! final figure); `area`, each run's mean return over all its epochs, the area under its
//! learning curve at equal env steps (what "learns faster" compares). Epochs in which no
//! episode ended (a Gather episode is thousands of steps) have no return and are left out.

use super::*;

/// The arms, as `deploy/specs/hippo_gather/` names them (`bench learn --algos @<file>`).
pub const RANDOM_P: &str = "hippo_random_p";
pub const FIXED_P: &str = "hippo_fixed_p";
pub const NO_SKILL_BASELINE: &str = "hippo_no_skill_baseline";
pub const PPO: &str = "ppo";
pub const ACTION_REPEAT: &str = "ppo_action_repeat";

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

    fn text(&self) -> String {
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
    pub words: &'static str,
    pub source: &'static str,
    pub comparisons: &'static [(&'static str, &'static str, Measure)],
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

/// The claims page of `task` from each arm's runs (per seed, the epochs' mean returns);
/// `seeds` is the most seeds any arm of the folder has.
pub fn page(task: Task, runs: &BTreeMap<String, Vec<Vec<f64>>>, seeds: usize) -> String {
    let mut page = format!(
        "# The HiPPO paper's claims on {task}\n\nEach claim's comparisons, arm against arm: per-seed values, mean ± half-range over seeds. \
         `final` is a run's mean return over its last 3 epochs, `area` over all its epochs (the area under its learning curve at equal \
         env steps). A comparison is *apart* when the seeds' ranges do not overlap, *above* when only the mean is. A claim holds when \
         every comparison is apart, holds in part when one is above or apart, and does not hold otherwise (the rule was fixed before \
         the runs).\n\n| claim | where | comparison | verdict |\n|---|---|---|---|\n"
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
            let word = match s {
                Standing::Apart => "apart",
                Standing::Above => "above",
                Standing::NotAbove => "not above",
            };
            lines.push(format!("{a} {ma:.2} ± {sa:.2} against {b} {mb:.2} ± {sb:.2} ({}): {word}", measure.name()));
        }
        let verdict = if missing.is_empty() { Verdict::of(&standings) } else { Verdict::Pending(missing.join("; ")) };
        page.push_str(&format!("| {} | {} | {} | {} |\n", claim.words, claim.source, lines.join("<br>"), verdict.text()));
    }
    page
}

/// Writes `claims-<task>.md` in `out` from the benchmark's runs of `task`, where any of the
/// claims' arms ran.
pub fn write(out: &Path, task: Task, outcome: &Outcome) -> anyhow::Result<()> {
    let arms = [RANDOM_P, FIXED_P, NO_SKILL_BASELINE, PPO, ACTION_REPEAT];
    let mut runs = BTreeMap::new();
    for arm in arms {
        if let Some(arm_runs) = outcome.runs.get(&(task, arm.to_string())) {
            // An epoch in which no episode ended has no return (Gather's episodes are long).
            let returns = |run: &Vec<EpochMetrics>| run.iter().filter(|e| e.episodes > 0).map(|e| e.episodic_return).collect();
            runs.insert(arm.to_string(), arm_runs.iter().map(returns).collect());
        }
    }
    if runs.is_empty() {
        return Ok(());
    }
    let seeds = outcome.runs.iter().filter(|((t, _), _)| *t == task).map(|(_, r)| r.len()).max().unwrap_or(0);
    let path = out.join(format!("claims-{task}.md"));
    std::fs::write(&path, page(task, &runs, seeds)).with_context(|| format!("writing {}", path.display()))?;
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
        let page = page(Task::SnakeGather, &runs, 3);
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
        let page = super::page(Task::SnakeGather, &flat, 1);
        assert!(page.lines().any(|l| l.starts_with("| training from scratch") && l.ends_with("| does not hold |")), "{page}");
    }
}
