//! The DSR paper's claims (its Section 6 and the captions of Figs. 6–9), judged from a
//! benchmark folder's records and written beside its tables (`claims-dsr.md`), so the
//! verdicts are the records' and nobody's prose.
//!
//! The rule, fixed before any run of the experiment was made, is the HiPPO page's
//! ([`super::claims`]): a comparison "a above b" on a measure takes each arm's per-seed
//! values and is **apart** when a's mean less its half-range exceeds b's mean plus b's,
//! **above** when only a's mean exceeds b's; a claim **holds** when every comparison is
//! apart, **holds in part** when one is above or apart, and **does not hold** otherwise.
//! A comparison the paper words as a negation ("does not improve at all", "does not
//! reduce") is met by its reverse: apart when the seeds give a not above b at all, above
//! when only the ranges overlap. "No significant change" (Fig. 9) is met when neither
//! arm's range is apart from the other's. "Lower variance" compares the seeds' half-ranges.
//! A claim is **pending** while an arm of it has fewer than [`PAPER_SEEDS`] seeds.
//!
//! The measures, of a run's success per epoch: `final`, the mean of its last 3 epochs;
//! `area`, the mean over all its epochs (the area under its curve at equal env steps, what
//! sample efficiency compares); `start`, the mean of its first 3 epochs. Fig. 8's
//! comparison reads `praxis bench with-without`'s records in [`FIG8_DIR`]; Fig. 9's arms are
//! the folder's `dsr+…` arms on table_cleanup (`dsr+dsr.rnd_k=…`, `…rnd_c=…`,
//! `…rnd_rounds=…`).
//!
//! Only the paper's setting is judged: a run on another variant than `paper`, or whose
//! skills came from another dataset size than the paper's or with an interactive expert,
//! is left out, named.

use super::*;

/// Seeds per arm before a claim is judged: the paper's four.
pub const PAPER_SEEDS: usize = 4;

/// The folder of Fig. 8's `praxis bench with-without` records inside the benchmark's.
pub const FIG8_DIR: &str = "fig8";

const SP: Task = Task::SlipperyPush;
const TC: Task = Task::TableCleanup;
const PS: Task = Task::PyramidStack;
const CH: Task = Task::ComplexHook;
const TASKS: [Task; 4] = [SP, TC, PS, CH];

/// What a comparison reads of each run's success per epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    Final,
    Area,
    Start,
}

impl Measure {
    fn name(self) -> &'static str {
        match self {
            Self::Final => "final",
            Self::Area => "area",
            Self::Start => "start",
        }
    }

    /// One run's value.
    pub fn of(self, success: &[f64]) -> f64 {
        let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len().max(1) as f64;
        match self {
            Self::Final => mean(&success[success.len().saturating_sub(3)..]),
            Self::Area => mean(success),
            Self::Start => mean(&success[..success.len().min(3)]),
        }
    }
}

/// How a comparison is met.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// a above b.
    Above,
    /// a not above b (the paper's negations).
    NotAbove,
    /// Neither apart from the other.
    Level,
    /// a's seeds spread less than b's.
    LowerSpread,
}

/// One comparison on one task: arm a's measure against arm b's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Comparison {
    pub task: Task,
    pub a: (String, Measure),
    pub b: (String, Measure),
    pub kind: Kind,
}

fn cmp(task: Task, a: &str, ma: Measure, kind: Kind, b: &str, mb: Measure) -> Comparison {
    Comparison { task, a: (a.to_string(), ma), b: (b.to_string(), mb), kind }
}

/// One of the paper's claims: its words, where, and its comparisons.
pub struct Claim {
    pub words: &'static str,
    pub source: &'static str,
    pub comparisons: Vec<Comparison>,
}

/// The claims, in the paper's order; `fig9` are the folder's Fig. 9 arms.
pub fn claims(fig9: &[String]) -> Vec<Claim> {
    use Kind::*;
    use Measure::*;
    let each = |tasks: &[Task], f: &dyn Fn(Task) -> Vec<Comparison>| tasks.iter().flat_map(|&t| f(t)).collect::<Vec<_>>();
    vec![
        Claim {
            words: "DSR achieves the highest performance, except for slightly lower performance than ReSkill in SlippyPush",
            source: "Fig. 6",
            comparisons: each(&TASKS, &|t| {
                let mut rivals = vec!["spirl_sac", "skill_critic", "ppo_bc", "ppo"];
                if t != SP {
                    rivals.push("reskill");
                }
                rivals.into_iter().map(|r| cmp(t, "dsr", Final, Above, r, Final)).collect()
            }),
        },
        Claim {
            words: "… slightly lower performance than ReSkill in SlippyPush",
            source: "Fig. 6",
            comparisons: vec![cmp(SP, "reskill", Final, Above, "dsr", Final)],
        },
        Claim {
            words: "… but DSR shows significantly lower variance",
            source: "Fig. 6",
            comparisons: vec![cmp(SP, "dsr", Final, LowerSpread, "reskill", Final)],
        },
        Claim {
            words: "SPiRL can only solve ComplexHook and SlippyPush, and its performance is limited",
            source: "Fig. 6",
            comparisons: each(&TASKS, &|t| vec![cmp(t, "dsr", Final, Above, "spirl_sac", Final)]),
        },
        Claim {
            words: "Without the warm start phase … Skill-Critic … eventually suffers performance collapses in all the tasks",
            source: "Fig. 6",
            comparisons: each(&TASKS, &|t| vec![cmp(t, "skill_critic", Area, Above, "skill_critic", Final)]),
        },
        Claim {
            words: "PPO+BC suffers from low sample efficiency",
            source: "Fig. 6",
            comparisons: each(&TASKS, &|t| vec![cmp(t, "dsr", Area, Above, "ppo_bc", Area)]),
        },
        Claim {
            words: "PPO doesn't even improve performance at all",
            source: "Fig. 6",
            comparisons: each(&TASKS, &|t| vec![cmp(t, "ppo", Final, NotAbove, "ppo", Start)]),
        },
        Claim {
            words: "If skills are kept fixed, the asymptotic performance are limited",
            source: "Fig. 7",
            comparisons: each(&TASKS, &|t| vec![cmp(t, "dsr", Final, Above, "no_refinement", Final)]),
        },
        Claim {
            words: "the skill space collapse caused by direct skill refinement destroys the low-level policy and the performance is not improved at all [PyramidStack]",
            source: "Fig. 7",
            comparisons: vec![cmp(PS, "direct_refinement", Final, NotAbove, "direct_refinement", Start)],
        },
        Claim {
            words: "our method can still improve the performance in PyramidStack where direct skill refinement fails",
            source: "Fig. 7",
            comparisons: vec![cmp(PS, "dsr", Final, Above, "dsr", Start), cmp(PS, "dsr", Final, Above, "direct_refinement", Final)],
        },
        Claim {
            words: "Under the same high-level policy, skills with refinement lead to higher performance",
            source: "Fig. 8",
            // Read from the with-without records (`page`).
            comparisons: Vec::new(),
        },
        Claim {
            words: "When the extracted skills are well initialized …, refining the skills directly can still improve the performance [TableCleanup, ComplexHook, SlipperyPush]",
            source: "Section 6",
            comparisons: each(&[TC, CH, SP], &|t| vec![cmp(t, "direct_refinement", Final, Above, "no_refinement", Final)]),
        },
        Claim {
            words: "though the dynamical skill refinement is a conservative measure, it does not reduce the sample efficiency",
            source: "Section 6",
            comparisons: each(&[TC, CH, SP], &|t| vec![cmp(t, "direct_refinement", Area, NotAbove, "dsr", Area)]),
        },
        Claim {
            words: "modifying the hyper-parameters in the certain intervals centered in the hand-scripted values results in no significant changes in performance",
            source: "Fig. 9",
            comparisons: fig9.iter().map(|arm| cmp(TC, "dsr", Final, Level, arm, Final)).collect(),
        },
    ]
}

/// How `a`'s values stand against `b`'s for a comparison of `kind`, as the verdict reads it.
pub fn standing_of(kind: Kind, a: &[f64], b: &[f64]) -> claims::Standing {
    use claims::Standing::*;
    match kind {
        Kind::Above => claims::standing(a, b),
        Kind::NotAbove => match claims::standing(a, b) {
            Apart => NotAbove,
            Above => Above,
            NotAbove => Apart,
        },
        Kind::Level => {
            let apart = claims::standing(a, b) == Apart || claims::standing(b, a) == Apart;
            if apart { NotAbove } else { Apart }
        }
        Kind::LowerSpread => {
            if mean_spread(a).1 < mean_spread(b).1 {
                Apart
            } else {
                NotAbove
            }
        }
    }
}

/// One comparison's two sides, named, with their per-seed values in %.
struct Pair {
    task: Task,
    a: String,
    va: Vec<f64>,
    b: String,
    vb: Vec<f64>,
    kind: Kind,
}

/// The judged runs: (task, arm) → each seed's success per epoch.
pub type Runs = BTreeMap<(Task, String), Vec<Vec<f64>>>;

/// The claims page from `runs`, Fig. 8's records and the names of the runs left out.
pub fn page(runs: &Runs, fig8: &[with_without::WithWithout], fig9: &[String], left_out: &[String]) -> String {
    let mut page = String::from(
        "# The DSR paper's claims\n\nEach claim's comparisons, arm against arm on one task: per-seed values, mean ± half-range over \
         seeds, in % of episodes. `final` is a run's success over its last 3 epochs, `area` over all its epochs, `start` over its \
         first 3. A comparison is *apart* when the seeds' ranges do not overlap, *above* when only the mean is; a negated one \
         (*not above*) is met in reverse, *level* when neither range is apart from the other. A claim holds when every comparison \
         is apart (or met), holds in part when one is above or apart, and does not hold otherwise; the rule was fixed before the \
         runs. Only the paper's setting is judged: its shifted variant, skills from its 40 000-episode datasets, no interactive \
         expert.\n\n| claim | where | comparisons | verdict |\n|---|---|---|---|\n",
    );
    let values = |task: Task, arm: &str, measure: Measure| -> Vec<f64> {
        runs.get(&(task, arm.to_string())).map(|r| r.iter().map(|s| 100.0 * measure.of(s)).collect()).unwrap_or_default()
    };
    for claim in &claims(fig9) {
        let (mut lines, mut standings, mut missing) = (Vec::new(), Vec::new(), BTreeSet::new());
        let fig8_claim = claim.source == "Fig. 8";
        let pairs: Vec<Pair> = if fig8_claim {
            TASKS
                .iter()
                .map(|&t| {
                    let mut seen = BTreeSet::new();
                    let of: Vec<&with_without::WithWithout> =
                        fig8.iter().filter(|r| r.task == t.to_string() && r.arm == "dsr" && seen.insert(r.seed)).collect();
                    let with = of.iter().map(|r| 100.0 * r.with).collect();
                    let without = of.iter().map(|r| 100.0 * r.without).collect();
                    Pair { task: t, a: "dsr with refinement".into(), va: with, b: "without".into(), vb: without, kind: Kind::Above }
                })
                .collect()
        } else {
            claim
                .comparisons
                .iter()
                .map(|c| {
                    let label = |(arm, m): &(String, Measure)| format!("{arm} ({})", m.name());
                    let (va, vb) = (values(c.task, &c.a.0, c.a.1), values(c.task, &c.b.0, c.b.1));
                    Pair { task: c.task, a: label(&c.a), va, b: label(&c.b), vb, kind: c.kind }
                })
                .collect()
        };
        if pairs.is_empty() {
            missing.insert("no runs of its arms".to_string());
        }
        for Pair { task, a, va, b, vb, kind } in pairs {
            for (name, v) in [(&a, &va), (&b, &vb)] {
                if v.len() < PAPER_SEEDS {
                    missing.insert(format!("{task} {name}: {} of {PAPER_SEEDS} seeds", v.len()));
                }
            }
            if va.is_empty() || vb.is_empty() {
                continue;
            }
            let s = standing_of(kind, &va, &vb);
            standings.push(s);
            let relation = match kind {
                Kind::Above => "against",
                Kind::NotAbove => "not above",
                Kind::Level => "level with",
                Kind::LowerSpread => "spreads less than",
            };
            let ((ma, sa), (mb, sb)) = (mean_spread(&va), mean_spread(&vb));
            lines.push(format!("{task}: {a} {ma:.1} ± {sa:.1} {relation} {b} {mb:.1} ± {sb:.1}: {}", s.word()));
        }
        let verdict = if missing.is_empty() {
            claims::Verdict::of(&standings)
        } else {
            claims::Verdict::Pending(missing.into_iter().collect::<Vec<_>>().join("; "))
        };
        page.push_str(&format!("| {} | {} | {} | {} |\n", claim.words, claim.source, lines.join("<br>"), verdict.text()));
    }
    if !left_out.is_empty() {
        page.push_str(&format!("\nLeft out: {}.\n", left_out.join("; ")));
    }
    page
}

/// Why a run is not the paper's setting, if it is not: its variant, its skills' dataset
/// size, an interactive expert (from its `provenance`, as its bench.json records it).
pub fn not_the_papers(config: &praxis_proto::config::RunConfig, provenance: &str) -> Option<String> {
    let mut why = Vec::new();
    if config.variant != Variant::Paper {
        why.push(format!("variant {}", config.variant));
    }
    let demos = format!("({} episodes)", crate::demos::EPISODES);
    if config.algo.info().learns_from != praxis_proto::registry::LearnsFrom::EnvSteps && !provenance.contains(&demos) {
        why.push(format!("skills not from {} episodes", crate::demos::EPISODES));
    }
    if provenance.contains("DAgger") {
        why.push("an interactive expert".into());
    }
    (!why.is_empty()).then(|| why.join(", "))
}

/// Whether `label` is one of Fig. 9's arms: DSR with one of k, c or the predictor's rounds
/// changed, and nothing else.
pub fn fig9_arm(label: &str) -> bool {
    label
        .strip_prefix("dsr+")
        .is_some_and(|rest| !rest.contains('+') && ["dsr.rnd_k=", "dsr.rnd_c=", "dsr.rnd_rounds="].iter().any(|key| rest.starts_with(key)))
}

/// Writes `claims-dsr.md` in `out` from every run record in `folder` on the manipulation
/// tasks (not only an invocation's runs, so a `bench learn` of some tasks or arms keeps
/// the others' verdicts), where any run is of the paper's setting; with none, a page left
/// from earlier records is removed.
pub fn write(out: &Path, folder: &Path) -> anyhow::Result<()> {
    let (mut runs, mut left_out, mut fig9): (Runs, Vec<String>, Vec<String>) = (BTreeMap::new(), Vec::new(), Vec::new());
    let mut judged_dsr = BTreeSet::new();
    for record in table::read_records(folder)? {
        if !TASKS.contains(&record.task) {
            continue;
        }
        let (task, label, seed) = (record.task, record.label.clone(), record.config.seed);
        if let Some(why) = not_the_papers(&record.config, &record.recorded.provenance) {
            left_out.push(format!("{task} {label} seed {seed}: {why}"));
            continue;
        }
        if task == TC && fig9_arm(&label) && !fig9.contains(&label) {
            fig9.push(label.clone());
        }
        if label == "dsr" {
            judged_dsr.insert((task.to_string(), seed));
        }
        runs.entry((task, label)).or_default().push(record.epochs.iter().map(|e| e.success_rate).collect());
    }
    let path = out.join("claims-dsr.md");
    if runs.is_empty() {
        if path.exists() {
            std::fs::remove_file(&path).with_context(|| format!("removing the stale {}", path.display()))?;
        }
        return Ok(());
    }
    // Fig. 8's records of the judged DSR runs only.
    let fig8: Vec<with_without::WithWithout> = with_without::read_records(&folder.join(FIG8_DIR).join("with_without.jsonl"))?
        .into_iter()
        .filter(|r| {
            let judged = judged_dsr.contains(&(r.task.clone(), r.seed));
            if !judged && r.arm == "dsr" {
                left_out.push(format!("Fig. 8's {} seed {} (not a judged run of this folder)", r.task, r.seed));
            }
            judged
        })
        .collect();
    std::fs::write(&path, page(&runs, &fig8, &fig9, &left_out)).with_context(|| format!("writing {}", path.display()))?;
    println!("claims: {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(page: &str) -> BTreeMap<String, String> {
        page.lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| claim"))
            .map(|l| {
                let cells: Vec<&str> = l.split(" | ").collect();
                (cells[0].trim_start_matches("| ").to_string(), cells[3].trim_end_matches(" |").to_string())
            })
            .collect()
    }

    /// Made-up runs: each claim's verdict follows from its numbers, a claim with an arm
    /// short of seeds waits, and a negated comparison is met in reverse.
    #[test]
    fn the_page_judges_each_claim_by_the_rule_and_waits_for_missing_seeds() {
        let curve = |start: f64, end: f64| (0..10).map(|i| start + (end - start) * f64::from(i) / 9.0).collect::<Vec<f64>>();
        let seeds =
            |start: f64, end: f64| (0..4).map(|k| curve(start + 0.01 * f64::from(k), end + 0.01 * f64::from(k))).collect::<Vec<_>>();
        let mut runs: Runs = BTreeMap::new();
        for task in TASKS {
            runs.insert((task, "dsr".into()), seeds(0.1, 0.9));
            runs.insert((task, "no_refinement".into()), seeds(0.1, 0.5));
            runs.insert((task, "ppo".into()), seeds(0.0, 0.0));
            runs.insert((task, "direct_refinement".into()), seeds(0.1, if task == PS { 0.1 } else { 0.7 }));
        }
        let page = page(&runs, &[], &[], &[]);
        let verdicts = rows(&page);
        let verdict = |start: &str| verdicts.iter().find(|(k, _)| k.starts_with(start)).map(|(_, v)| v.clone()).unwrap();
        assert_eq!(verdict("If skills are kept fixed"), "holds", "{page}");
        assert_eq!(verdict("PPO doesn't even improve"), "holds", "a flat curve meets the negation: {page}");
        assert_eq!(verdict("the skill space collapse caused by direct"), "holds", "{page}");
        assert_eq!(verdict("our method can still improve"), "holds", "{page}");
        assert_eq!(verdict("When the extracted skills are well initialized"), "holds", "{page}");
        // DSR's area above direct refinement's: the negation "does not reduce" holds.
        assert_eq!(verdict("though the dynamical skill refinement"), "holds", "{page}");
        assert!(verdict("DSR achieves the highest performance").starts_with("pending (complex_hook ppo_bc (final): 0 of 4 seeds"));
        assert!(verdict("modifying the hyper-parameters").starts_with("pending (no runs of its arms"), "{page}");
        // One seed fewer: pending, naming it.
        runs.get_mut(&(TC, "no_refinement".into())).unwrap().pop();
        let page2 = super::page(&runs, &[], &[], &[]);
        assert!(
            rows(&page2)["If skills are kept fixed, the asymptotic performance are limited"]
                .contains("table_cleanup no_refinement (final): 3 of 4 seeds")
        );
        // ReSkill above DSR on slippery_push is the paper's exception, judged on its own; a
        // PPO that learns everywhere contradicts "does not improve at all".
        runs.insert((SP, "reskill".into()), seeds(0.1, 0.95));
        for task in TASKS {
            runs.insert((task, "ppo".into()), seeds(0.0, 0.5));
        }
        let verdicts = rows(&super::page(&runs, &[], &[], &[]));
        assert_eq!(verdicts["… slightly lower performance than ReSkill in SlippyPush"], "holds");
        assert_eq!(verdicts["PPO doesn't even improve performance at all"], "does not hold");
        // Fixed skills above DSR on one task: holds in part.
        runs.insert((TC, "no_refinement".into()), seeds(0.1, 0.95));
        assert_eq!(
            rows(&super::page(&runs, &[], &[], &[]))["If skills are kept fixed, the asymptotic performance are limited"],
            "holds in part"
        );
    }

    #[test]
    fn negated_level_and_spread_comparisons_are_met_as_the_rule_says() {
        use claims::Standing::*;
        let (low, high) = ([1.0, 1.1, 0.9], [3.0, 3.1, 2.9]);
        assert_eq!(standing_of(Kind::NotAbove, &low, &high), Apart);
        assert_eq!(standing_of(Kind::NotAbove, &high, &low), NotAbove);
        assert_eq!(standing_of(Kind::NotAbove, &[2.0, 3.0], &[1.9, 2.9]), Above, "above, the ranges overlapping");
        assert_eq!(standing_of(Kind::Level, &low, &[1.0, 1.5, 0.5]), Apart);
        assert_eq!(standing_of(Kind::Level, &low, &high), NotAbove);
        assert_eq!(standing_of(Kind::LowerSpread, &low, &[1.0, 2.0]), Apart);
        assert_eq!(standing_of(Kind::LowerSpread, &[1.0, 2.0], &low), NotAbove);
        assert_eq!((Measure::Final.of(&[0.0, 1.0, 2.0, 3.0, 4.0]), Measure::Start.of(&[0.0, 1.0, 2.0, 3.0, 4.0])), (3.0, 1.0));
    }

    #[test]
    fn only_the_papers_setting_is_judged() {
        let spec = RunSpec { task: "slippery_push".into(), algo: "dsr".into(), ..Default::default() };
        let mut config = praxis_coordinator::spec::settings(&spec, Path::new("runs"), &mut Vec::new());
        assert_eq!(config.variant, Variant::Paper, "the default of a skill run");
        let from = |p: &str| p.to_string();
        assert_eq!(not_the_papers(&config, &from("skills from the block demonstrations (40000 episodes)")), None);
        let why = not_the_papers(&config, &from("skills from the block demonstrations (600 episodes)")).unwrap();
        assert!(why.contains("skills not from 40000 episodes"), "{why}");
        let expert = "skills from the block demonstrations + the skills' DAgger: 400 source episodes per task labelled by the scripted controller (40000 episodes)";
        assert_eq!(not_the_papers(&config, &from(expert)).as_deref(), Some("an interactive expert"));
        config.variant = Variant::Downstream;
        config.algo = Algo::Ppo;
        assert_eq!(not_the_papers(&config, &from("its own env steps only")).as_deref(), Some("variant downstream"));
        for (label, is) in [("dsr+dsr.rnd_k=-200", true), ("dsr+dsr.rnd_rounds=5", true), ("dsr+dsr.low_init_log_std=-2", false)] {
            assert_eq!(fig9_arm(label), is, "{label}");
        }
        assert!(!fig9_arm("dsr+dsr.rnd_c=0.02+dsr.rnd_k=-200") && !fig9_arm("dsr") && !fig9_arm("reskill+dsr.rnd_c=0.02"));
    }

    /// `write` reads every record of the folder: the paper's runs are judged, the others
    /// left out and named, Fig. 8's records only of judged DSR runs, and with no judged run
    /// the page goes.
    #[test]
    fn the_page_is_written_from_the_folders_records_judging_only_the_papers_runs() {
        let fresh = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/results/fresh");
        let dir = std::env::temp_dir().join(format!("praxis-dsr-claims-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let copy = |name: &str, paper: bool| {
            std::fs::create_dir_all(dir.join(name)).unwrap();
            for file in ["bench.json", "config.toml", "metrics.csv"] {
                let mut text = std::fs::read_to_string(fresh.join(name).join(file)).unwrap();
                if paper && file == "config.toml" {
                    text = text.replace("variant = \"downstream\"", "variant = \"paper\"");
                }
                if paper && file == "bench.json" {
                    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
                    json["provenance"] = "skills from the block demonstrations (40000 episodes)".into();
                    text = json.to_string();
                }
                std::fs::write(dir.join(name).join(file), text).unwrap();
            }
        };
        copy("slippery_push-dsr-s101", true);
        copy("slippery_push-no_refinement-s101", true);
        copy("slippery_push-dsr-s102", false);
        std::fs::create_dir_all(dir.join(FIG8_DIR)).unwrap();
        let fig8 = |seed: u64| {
            let r = with_without::WithWithout {
                task: "slippery_push".into(),
                arm: "dsr".into(),
                seed,
                epoch: 500,
                episodes: 100,
                with: 0.9,
                without: 0.8,
            };
            serde_json::to_string(&r).unwrap() + "\n"
        };
        std::fs::write(dir.join(FIG8_DIR).join("with_without.jsonl"), fig8(101) + &fig8(102)).unwrap();
        write(&dir, &dir).unwrap();
        let page = std::fs::read_to_string(dir.join("claims-dsr.md")).unwrap();
        assert!(page.contains("slippery_push: dsr (final) 9"), "{page}");
        assert!(page.contains("against no_refinement (final) 8"), "{page}");
        assert!(page.contains("slippery_push dsr (final): 1 of 4 seeds"), "{page}");
        assert!(page.contains("slippery_push: dsr with refinement 90.0 ± 0.0 against without 80.0 ± 0.0: apart"), "{page}");
        assert!(page.contains("slippery_push dsr seed 102: variant downstream, skills not from 40000 episodes"), "{page}");
        assert!(page.contains("Fig. 8's slippery_push seed 102 (not a judged run of this folder)"), "{page}");
        // No judged run left: the page is removed, not kept stale.
        std::fs::remove_dir_all(dir.join("slippery_push-dsr-s101")).unwrap();
        std::fs::remove_dir_all(dir.join("slippery_push-no_refinement-s101")).unwrap();
        write(&dir, &dir).unwrap();
        assert!(!dir.join("claims-dsr.md").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
