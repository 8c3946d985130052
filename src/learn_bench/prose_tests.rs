//! The prose of docs/results/fresh/README.md, and of the results index's paragraph on it,
//! against the committed run records: every figure of its "Against the DSR paper"
//! sections (a percentage, a difference in points, thousands of env steps, an epoch) must
//! be one the records give for the arms its sentence names (on the tasks it names, in the
//! index), and its totals of runs and run time are recomputed.
//!
//! A figure is checked at the precision it is printed with, against the values of the
//! arms its sentence names (its bullet's, where the sentence names none; the task's,
//! where the bullet names none): each seed's final (mean of the last 3 epochs), best
//! 3-epoch mean and best epoch, the 3-epoch means at the tables' four budgets, the arm's
//! mean and half-range of those, steps to 50 %, the differences of two arms' means, and
//! the seeds 1–3 cells of docs/results/README.md for "on seeds 1–3". A bound ("above 88 %",
//! "under 7 %") is not a figure and is only used as the threshold of an epoch beside it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use praxis_proto::config::Task;
use praxis_proto::grpc::EpochMetrics;

use super::mean_spread;

/// The tasks of the fresh-seed benchmark.
const TASKS: [Task; 4] = [Task::SlipperyPush, Task::TableCleanup, Task::PyramidStack, Task::ComplexHook];

/// The arms of the fresh-seed benchmark, by label.
const ARMS: [&str; 12] = [
    "dsr",
    "no_refinement",
    "direct_refinement",
    "reskill",
    "spirl",
    "ppo",
    "ppo_bc",
    "ppo_bc_dagger",
    "hippo",
    "multires",
    "multires_dsr",
    "dapg",
];

/// How a sentence names arms: a phrase, and the arms it means. Longer phrases first, and a
/// matched phrase is blanked out, so `ppo_bc_dagger` is not also `ppo_bc` or `ppo`.
const NAMES: &[(&str, &[&str])] = &[
    ("`ppo_bc_dagger`", &["ppo_bc_dagger"]),
    ("`multires_dsr`", &["multires_dsr"]),
    ("`direct_refinement`", &["direct_refinement"]),
    ("`no_refinement`", &["no_refinement"]),
    ("`multires`", &["multires"]),
    ("`reskill`", &["reskill"]),
    ("`ppo_bc`", &["ppo_bc"]),
    ("`spirl`", &["spirl"]),
    ("`hippo`", &["hippo"]),
    ("`dapg`", &["dapg"]),
    ("`dsr`", &["dsr"]),
    ("`ppo`", &["ppo"]),
    ("multi-resolution arms", &["multires", "multires_dsr"]),
    ("multi-resolution skills", &["multires"]),
    ("one-resolution skill arm", &["dsr", "no_refinement", "direct_refinement", "reskill", "spirl"]),
    ("skill arm", &["dsr", "no_refinement", "direct_refinement", "reskill", "spirl"]),
    ("started from a clone", &["ppo_bc", "ppo_bc_dagger", "dapg"]),
    ("fixed skills", &["no_refinement"]),
    ("NoRefinement", &["no_refinement"]),
    ("PPO+BC", &["ppo_bc"]),
    ("HiPPO", &["hippo"]),
    ("ReSkill", &["reskill"]),
    ("SPiRL", &["spirl"]),
    ("DSR", &["dsr"]),
    ("PPO", &["ppo"]),
];

/// The arms `text` names.
fn arms_in(text: &str) -> BTreeSet<&'static str> {
    let mut rest = text.to_string();
    let mut arms = BTreeSet::new();
    for (phrase, named) in NAMES {
        if rest.contains(phrase) {
            arms.extend(named.iter().copied());
            rest = rest.replace(phrase, &" ".repeat(phrase.len()));
        }
    }
    arms
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unit {
    Percent,
    Points,
    /// Thousands of env steps.
    KSteps,
    Epoch,
}

/// One number of the prose: its value, the decimals it is printed with, and what it is.
#[derive(Debug, Clone)]
struct Figure {
    text: String,
    value: f64,
    decimals: usize,
    unit: Option<Unit>,
    /// Written as a bound ("under 7 %"), not a figure.
    bound: bool,
}

impl Figure {
    fn matches(&self, candidate: f64) -> bool {
        (candidate - self.value).abs() <= 0.5 * 10f64.powi(-(self.decimals as i32)) + 1e-9
    }
}

/// Words before a number that make it a count or a name, not a figure.
const NOT_FIGURES: [&str; 6] = ["seed ", "seeds ", "Seed ", "Seeds ", "rounds ", "best "];
const BOUNDS: [&str; 4] = ["above ", "under ", "below ", "over "];

/// The numbers of `sentence`, each with its unit: the one written after it, or after the
/// next number of a list or range (`10.1, 13.9 and 21.0 %`, `16–33 k`, `a ± b %`).
fn figures(sentence: &str) -> Vec<Figure> {
    let chars: Vec<char> = sentence.chars().collect();
    let text = |from: usize, to: usize| chars[from..to].iter().collect::<String>();
    // (end, figure, joined to the next number, a count rather than a figure)
    let mut found: Vec<(usize, Figure, bool, bool)> = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let starts =
            chars[i].is_ascii_digit() && (i == 0 || !(chars[i - 1].is_alphanumeric() || chars[i - 1] == '_' || chars[i - 1] == '.'));
        if !starts {
            i += 1;
            continue;
        }
        let start = i;
        while i < chars.len() && chars[i].is_ascii_digit() {
            i += 1;
        }
        // Thousands written with a space: `1 024 k`, `2 048 000`.
        if i - start <= 3 {
            while i + 3 < chars.len() && chars[i] == ' ' && chars[i + 1..i + 4].iter().all(char::is_ascii_digit) {
                if chars.get(i + 4).is_some_and(char::is_ascii_digit) {
                    break;
                }
                i += 4;
            }
        }
        let mut decimals = 0;
        if i + 1 < chars.len() && chars[i] == '.' && chars[i + 1].is_ascii_digit() {
            i += 1;
            while i < chars.len() && chars[i].is_ascii_digit() {
                i += 1;
                decimals += 1;
            }
        }
        let written = text(start, i);
        let value: f64 = written.replace(' ', "").parse().expect("digits");
        let before = text(0, start);
        let after = text(i, chars.len());
        let after = after.trim_start();
        let unit = if before.ends_with("epoch ") {
            Some(Unit::Epoch)
        } else if after.starts_with('%') {
            Some(Unit::Percent)
        } else if after.starts_with("point") || after.starts_with("-point") {
            Some(Unit::Points)
        } else if after.starts_with('k') && !after.chars().nth(1).is_some_and(char::is_alphanumeric) {
            Some(Unit::KSteps)
        } else if before.trim_end().ends_with('±') {
            Some(Unit::Percent)
        } else {
            None
        };
        // Joined to the next number, past this one's `%` where it has one (`88 % and 80 %`).
        let next = after.strip_prefix('%').unwrap_or(after).trim_start();
        let joined = ["–", "/", ",", "and ", "against ", "±", "to "]
            .iter()
            .any(|sep| next.strip_prefix(sep).is_some_and(|rest| rest.trim_start().starts_with(|c: char| c.is_ascii_digit() || c == '±')));
        let bound = BOUNDS.iter().any(|b| before.ends_with(b));
        // `seeds 1–3`: the range's end is a count as its start is.
        let counted = NOT_FIGURES.iter().any(|w| before.ends_with(w))
            || found.last().is_some_and(|(end, _, _, counted)| *counted && text(*end, start).trim() == "–");
        let figure = Figure { text: written, value, decimals, unit: if counted { None } else { unit }, bound };
        found.push((i, figure, joined && !counted, counted));
    }
    // A bound's list is bounds: `above 88 % and 80 %`.
    for k in 1..found.len() {
        if found[k - 1].2 && found[k - 1].1.bound {
            found[k].1.bound = true;
        }
    }
    // A number without a unit of its own takes that of the list it is joined to.
    for k in (0..found.len()).rev() {
        if found[k].1.unit.is_none() && found[k].2 && k + 1 < found.len() {
            let next = found[k + 1].1.unit;
            found[k].1.unit = next;
        }
    }
    found.into_iter().map(|(_, f, _, _)| f).collect()
}

/// A run's success per epoch, and its steps.
struct Run {
    success: Vec<f64>,
    steps: Vec<u64>,
}

impl Run {
    fn of(epochs: &[EpochMetrics]) -> Self {
        Run { success: epochs.iter().map(|e| e.success_rate).collect(), steps: epochs.iter().map(|e| e.total_env_steps).collect() }
    }

    /// The mean of the 3 epochs ending at index `at` (fewer at the start).
    fn smoothed(&self, at: usize) -> f64 {
        let from = (at + 1).saturating_sub(3);
        self.success[from..=at].iter().sum::<f64>() / (at + 1 - from) as f64
    }

    fn last(&self) -> usize {
        self.success.len() - 1
    }

    fn best3(&self) -> (f64, usize) {
        (0..self.success.len()).map(|i| (self.smoothed(i), i + 1)).fold((f64::MIN, 0), |a, b| if b.0 > a.0 { b } else { a })
    }

    fn best1(&self) -> (f64, usize) {
        self.success.iter().zip(1..).map(|(&s, e)| (s, e)).fold((f64::MIN, 0), |a, b| if b.0 > a.0 { b } else { a })
    }

    /// The tables' four budgets: a quarter, a half, three quarters and all of the epochs.
    fn budgets(&self) -> Vec<usize> {
        [0.25, 0.5, 0.75, 1.0].iter().map(|f| ((self.success.len() as f64 * f).ceil() as usize).max(1) - 1).collect()
    }

    fn to_half(&self) -> Option<u64> {
        self.success.iter().zip(&self.steps).find(|(s, _)| **s >= 0.5).map(|(_, &n)| n)
    }
}

/// Each (task, arm label)'s runs, in seed order.
type Runs = BTreeMap<(Task, String), Vec<Run>>;

/// The committed records of `folder`: the runs, and each run's (task, arm, wall time).
fn records(folder: &Path) -> (Runs, Vec<(Task, String, f64)>) {
    let mut runs: BTreeMap<(Task, String, u64), Run> = BTreeMap::new();
    let mut walls = Vec::new();
    for record in super::table::read_records(folder).unwrap() {
        walls.push((record.task, record.label.clone(), record.wall_s));
        runs.insert((record.task, record.label, record.config.seed), Run::of(&record.epochs));
    }
    let mut by_arm: Runs = BTreeMap::new();
    for ((task, label, _), run) in runs {
        by_arm.entry((task, label)).or_default().push(run);
    }
    (by_arm, walls)
}

/// The cells of docs/results/README.md's seeds 1–3 grid: (task, arm) → (mean, spread) in %.
fn tuning_cells(readme: &str) -> BTreeMap<(Task, String), (f64, f64)> {
    let table: Vec<&str> = readme.lines().skip_while(|l| !l.starts_with("| algo |")).take_while(|l| l.starts_with('|')).collect();
    let tasks: Vec<Task> = table[0].split('|').map(str::trim).skip(2).filter(|s| !s.is_empty()).map(|s| s.parse().unwrap()).collect();
    let mut cells = BTreeMap::new();
    for row in &table[2..] {
        let columns: Vec<&str> = row.split('|').map(str::trim).collect();
        for (task, cell) in tasks.iter().zip(&columns[2..]) {
            let cell = cell.trim_matches('*');
            if let Some((mean, rest)) = cell.split_once(" ± ") {
                let spread = rest.split(" %").next().unwrap().trim_matches('*');
                // `spirl (on-policy PPO form)`: the arm is the first word.
                let arm = columns[1].split_whitespace().next().unwrap().to_string();
                cells.insert((*task, arm), (mean.parse().unwrap(), spread.parse().unwrap()));
            }
        }
    }
    cells
}

/// The records' figures, and the tuning seeds' cells.
struct Figures<'a> {
    runs: &'a Runs,
    tuning: &'a BTreeMap<(Task, String), (f64, f64)>,
}

impl Figures<'_> {
    fn arm(&self, task: Task, arm: &str) -> &[Run] {
        self.runs.get(&(task, arm.to_string())).map_or(&[], Vec::as_slice)
    }

    fn final_mean(&self, task: Task, arm: &str) -> f64 {
        let finals: Vec<f64> = self.arm(task, arm).iter().map(|r| r.smoothed(r.last())).collect();
        100.0 * mean_spread(&finals).0
    }

    /// What the records give for `arms` of `task` in `unit`; `thresholds` (fractions) for
    /// the epochs at which a run first reaches one.
    fn candidates(&self, task: Task, arms: &BTreeSet<&str>, unit: Unit, thresholds: &[f64]) -> Vec<f64> {
        let mut out = Vec::new();
        for &arm in arms {
            let runs = self.arm(task, arm);
            let tuning = self.tuning.get(&(task, arm.to_string()));
            match unit {
                Unit::Percent => {
                    out.push(50.0);
                    for run in runs {
                        // The final, the best, and the start (the first epoch, the first 3).
                        let start = [run.success[0], run.smoothed(2.min(run.last()))];
                        out.extend([run.smoothed(run.last()), run.best3().0, run.best1().0, start[0], start[1]].map(|v| 100.0 * v));
                        out.extend(run.budgets().iter().map(|&b| 100.0 * run.smoothed(b)));
                    }
                    let finals: Vec<f64> = runs.iter().map(|r| r.smoothed(r.last())).collect();
                    let (mean, spread) = mean_spread(&finals);
                    out.extend([100.0 * mean, 100.0 * spread]);
                    for b in 0..4 {
                        let at: Vec<f64> = runs.iter().map(|r| r.smoothed(r.budgets()[b])).collect();
                        let (mean, spread) = mean_spread(&at);
                        out.extend([100.0 * mean, 100.0 * spread]);
                    }
                    out.extend(tuning.iter().flat_map(|&&(m, s)| [m, s]));
                }
                Unit::Points => {
                    for run in runs {
                        out.push(100.0 * (run.best3().0 - run.smoothed(run.last())));
                    }
                    let finals: Vec<f64> = runs.iter().map(|r| r.smoothed(r.last())).collect();
                    out.push(100.0 * mean_spread(&finals).1);
                    for &other in arms {
                        out.push((self.final_mean(task, arm) - self.final_mean(task, other)).abs());
                        let pair = (tuning, self.tuning.get(&(task, other.to_string())));
                        if let (Some(a), Some(b)) = pair {
                            out.push((a.0 - b.0).abs());
                        }
                    }
                    // An arm's cell on the reporting seeds against the tuning seeds, on any task.
                    for other in Task::ALL {
                        if let Some(&(mean, _)) = self.tuning.get(&(*other, arm.to_string())) {
                            out.push((self.final_mean(*other, arm) - mean).abs());
                        }
                    }
                }
                Unit::KSteps => {
                    out.extend(runs.iter().filter_map(Run::to_half).map(|s| s as f64 / 1000.0));
                    let reached: Vec<f64> = runs.iter().filter_map(Run::to_half).map(|s| s as f64).collect();
                    if !reached.is_empty() {
                        out.push(mean_spread(&reached).0 / 1000.0);
                    }
                    for run in runs.iter().take(1) {
                        out.extend(run.budgets().iter().map(|&b| run.steps[b] as f64 / 1000.0));
                    }
                }
                Unit::Epoch => {
                    for run in runs {
                        out.extend([run.best3().1 as f64, run.best1().1 as f64]);
                        for &t in thresholds {
                            let first = |f: &dyn Fn(usize) -> f64| (0..run.success.len()).find(|&i| f(i) >= t).map(|i| i as f64 + 1.0);
                            out.extend(first(&|i| run.smoothed(i)));
                            out.extend(first(&|i| run.success[i]));
                        }
                    }
                }
            }
        }
        out
    }
}

/// The paragraphs and bullets of each "Against the DSR paper, <task>" section.
/// A section of prose: the task it is about (`None`: each sentence's, or every task), and
/// its paragraphs and bullets.
type Section = (Option<Task>, Vec<String>);

/// The sections checked: docs/results/fresh/README.md's "Against the DSR paper, <task>"
/// and docs/results/README.md's "On fresh seeds".
fn sections(readme: &str) -> Vec<Section> {
    let mut out: Vec<Section> = Vec::new();
    let mut current: Option<Section> = None;
    let mut block = String::new();
    let flush = |current: &mut Option<Section>, block: &mut String| {
        if let Some((_, blocks)) = current.as_mut()
            && !block.trim().is_empty()
        {
            blocks.push(block.trim().to_string());
        }
        block.clear();
    };
    for line in readme.lines() {
        if line.starts_with("## ") {
            flush(&mut current, &mut block);
            out.extend(current.take());
            current = match line.strip_prefix("## Against the DSR paper, ") {
                Some(task) => Some((Some(task.trim().parse().unwrap()), Vec::new())),
                None => (line == "## On fresh seeds").then(|| (None, Vec::new())),
            };
        } else if line.trim().is_empty() || line.starts_with("- ") {
            flush(&mut current, &mut block);
            block.push_str(line.strip_prefix("- ").unwrap_or(""));
        } else {
            block.push(' ');
            block.push_str(line.trim());
        }
    }
    flush(&mut current, &mut block);
    out.extend(current.take());
    out
}

/// Every figure of the sections that no record gives: (task, sentence, figure).
fn unmatched(readme: &str, records: &Figures) -> (usize, Vec<String>) {
    unmatched_in(&sections(readme), records)
}

/// [`unmatched`] of sections read already.
fn unmatched_in(sections: &[Section], records: &Figures) -> (usize, Vec<String>) {
    let (mut checked, mut failures) = (0, Vec::new());
    let named_tasks = |text: &str| -> Vec<Task> {
        let named: Vec<Task> = TASKS.iter().copied().filter(|t| text.contains(t.name())).collect();
        if named.is_empty() { TASKS.to_vec() } else { named }
    };
    for (section_task, blocks) in sections {
        let task_arms: BTreeSet<&str> = ARMS.iter().copied().collect();
        for block in blocks {
            let block_arms = arms_in(block);
            for sentence in block.split("; ").flat_map(|s| s.split(". ")) {
                let named = arms_in(sentence);
                let arms = [&named, &block_arms, &task_arms].into_iter().find(|a| !a.is_empty()).unwrap();
                let tasks = section_task.map_or_else(|| named_tasks(sentence), |t| vec![t]);
                let found = figures(sentence);
                let thresholds: Vec<f64> = found.iter().filter(|f| f.unit == Some(Unit::Percent)).map(|f| f.value / 100.0).collect();
                for figure in found.iter().filter(|f| !f.bound) {
                    let Some(unit) = figure.unit else { continue };
                    checked += 1;
                    let candidates: Vec<f64> = tasks.iter().flat_map(|&t| records.candidates(t, arms, unit, &thresholds)).collect();
                    if !candidates.iter().any(|&c| figure.matches(c)) {
                        let mut near = candidates.clone();
                        near.sort_by(|a, b| (a - figure.value).abs().total_cmp(&(b - figure.value).abs()));
                        near.truncate(3);
                        failures.push(format!("{tasks:?}: {} ({unit:?}) in {sentence:?}, arms {arms:?}; nearest {near:.2?}", figure.text));
                    }
                }
            }
        }
    }
    (checked, failures)
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn every_figure_of_the_fresh_seed_prose_is_one_its_records_give() {
    let (runs, walls) = records(&root().join("docs/results/fresh"));
    let tuning = tuning_cells(&std::fs::read_to_string(root().join("docs/results/README.md")).unwrap());
    assert!(tuning.len() >= 30, "the seeds 1–3 grid of docs/results/README.md: {tuning:?}");
    let given = Figures { runs: &runs, tuning: &tuning };
    let readme = std::fs::read_to_string(root().join("docs/results/fresh/README.md")).unwrap();
    let (checked, failures) = unmatched(&readme, &given);
    println!("{checked} figures checked");
    assert!(checked >= 150, "only {checked} figures found: the reader lost the sections");
    assert!(failures.is_empty(), "figures no record gives:\n{}", failures.join("\n"));
    // The results index's paragraph on these records, whose sentences name their tasks.
    let index = std::fs::read_to_string(root().join("docs/results/README.md")).unwrap();
    let (in_index, failures) = unmatched(&index, &given);
    println!("{in_index} figures checked in docs/results/README.md");
    assert!(in_index >= 10, "only {in_index} figures in docs/results/README.md's \"On fresh seeds\"");
    assert!(failures.is_empty(), "figures of docs/results/README.md no record gives:\n{}", failures.join("\n"));
    // A figure changed by a tenth, a difference by a point, an epoch by one: each is caught.
    for (from, to) in [("DSR (95.3 %)", "DSR (95.4 %)"), ("here it is 3.8", "here it is 4.8"), ("epoch 283", "epoch 284")] {
        assert!(readme.contains(from), "{from:?}");
        let (_, failures) = unmatched(&readme.replacen(from, to, 1), &given);
        assert_eq!(failures.len(), 1, "{to:?}: {failures:?}");
    }
    // Nudging any checked figure's last digit by one is caught in most places: the
    // candidates of a sentence's arms are few enough to tell figures apart.
    let (mut nudged, mut caught) = (0, 0);
    let read = sections(&readme);
    for (t, (_, blocks)) in read.iter().enumerate() {
        for (b, block) in blocks.iter().enumerate() {
            for sentence in block.split("; ").flat_map(|s| s.split(". ")) {
                for figure in figures(sentence).iter().filter(|f| f.unit.is_some() && !f.bound) {
                    let mut digits: Vec<char> = figure.text.chars().collect();
                    let last = digits.last_mut().unwrap();
                    *last = char::from_digit((last.to_digit(10).unwrap() + 1) % 10, 10).unwrap();
                    let changed = sentence.replacen(&figure.text, &digits.iter().collect::<String>(), 1);
                    let mut mutated = read.clone();
                    mutated[t].1[b] = block.replacen(sentence, &changed, 1);
                    nudged += 1;
                    caught += usize::from(!unmatched_in(&mutated, &given).1.is_empty());
                }
            }
        }
    }
    println!("{caught} of {nudged} nudged figures caught");
    assert!(caught * 5 >= nudged * 4, "only {caught} of {nudged} nudged figures were caught: the check no longer tells figures apart");
    // The totals: runs, run time, and each task's.
    let total: f64 = walls.iter().map(|w| w.2).sum();
    let hours = total / 3600.0;
    let thousands = |s: f64| {
        let s = s.round() as u64;
        if s >= 1000 { format!("{} {:03}", s / 1000, s % 1000) } else { s.to_string() }
    };
    let flat = readme.split_whitespace().collect::<Vec<_>>().join(" ");
    let line = format!("{} runs, {} s ({hours:.1} hours) of run time", walls.len(), thousands(total));
    assert!(flat.contains(&line), "{line:?}");
    let (shortest, longest) =
        (walls.iter().min_by(|a, b| a.2.total_cmp(&b.2)).unwrap(), walls.iter().max_by(|a, b| a.2.total_cmp(&b.2)).unwrap());
    let line = format!("{:.0} s (`{}`, {}) to {:.0} s (`{}`, {})", shortest.2, shortest.1, shortest.0, longest.2, longest.1, longest.0);
    assert!(flat.contains(&line), "{line:?}");
    let minutes = |task: Task| walls.iter().filter(|w| w.0 == task).map(|w| w.2).sum::<f64>() / 60.0;
    let line = format!(
        "slippery_push's 36 runs took {:.0} minutes of run time, table_cleanup's {:.0}, pyramid_stack's {:.0}, complex_hook's {:.0}",
        minutes(Task::SlipperyPush),
        minutes(Task::TableCleanup),
        minutes(Task::PyramidStack),
        minutes(Task::ComplexHook)
    );
    assert!(flat.contains(&line), "{line:?}");
}

#[test]
fn the_prose_reader_finds_each_figure_with_its_unit() {
    let units = |s: &str| figures(s).into_iter().map(|f| (f.text, f.unit, f.bound)).collect::<Vec<_>>();
    use Unit::*;
    assert_eq!(
        units("10.1, 13.9 and 27.4 % at 512 k, 1 024 k and 2 048 k steps"),
        [
            ("10.1".into(), Some(Percent), false),
            ("13.9".into(), Some(Percent), false),
            ("27.4".into(), Some(Percent), false),
            ("512".into(), Some(KSteps), false),
            ("1 024".into(), Some(KSteps), false),
            ("2 048".into(), Some(KSteps), false)
        ]
    );
    assert_eq!(
        units("seed 101's mean stays under 7 % until epoch 283, 2.1 points above, ±2.1, a 21-point lead"),
        [
            ("101".into(), None, false),
            ("7".into(), Some(Percent), true),
            ("283".into(), Some(Epoch), false),
            ("2.1".into(), Some(Points), false),
            ("2.1".into(), Some(Percent), false),
            ("21".into(), Some(Points), false)
        ]
    );
    assert_eq!(units("seeds 1–3 had 82.7 ± 0.5 %")[..2], [("1".into(), None, false), ("3".into(), None, false)]);
    assert_eq!(units("all above 88 % and 80 %").iter().map(|f| f.2).collect::<Vec<_>>(), [true, true], "a bound's list");
    assert_eq!(units("82.7 ± 0.5 %").iter().map(|f| f.1).collect::<Vec<_>>(), [Some(Percent), Some(Percent)]);
    assert_eq!(arms_in("`ppo_bc_dagger` and HiPPO, not PPO+BC"), BTreeSet::from(["ppo_bc_dagger", "hippo", "ppo_bc"]));
}
