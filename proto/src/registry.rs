//! The names a run is made of, as types: tasks, task variants, demonstration datasets,
//! algorithms and skill objectives, with what every process must know about each (a
//! task's dimensions, an algorithm's needs). One table per concept; every other crate
//! matches on these enums, never on their names, so adding a task or an algorithm is a
//! compile error everywhere it must be handled.
//!
//! Each enum reads and writes its snake_case name (serde, [`std::str::FromStr`],
//! [`std::fmt::Display`]); a name that is not known is answered with the kind of name,
//! the value and every known one ([`UnknownName`]).

use std::fmt;

/// A name that is none of its kind's known names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownName {
    /// What was named: `task`, `algo`, …
    pub what: &'static str,
    pub value: String,
    /// Every known name, comma-separated.
    pub known: String,
}

impl fmt::Display for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown {} {:?}; known: {}", self.what, self.value, self.known)
    }
}

impl std::error::Error for UnknownName {}

/// An enum of names: variants with their snake_case names, `ALL`, `name()`, `FromStr`,
/// `Display` and serde by name.
macro_rules! names {
    ($(#[$meta:meta])* $vis:vis enum $ty:ident ($what:literal) { $($(#[$vmeta:meta])* $variant:ident = $name:literal,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
        $vis enum $ty {
            $($(#[$vmeta])* #[serde(rename = $name)] $variant,)+
        }

        impl $ty {
            /// Every one, in table order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// The snake_case name, as in config files, specs and on the command line.
            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$variant => $name,)+
                }
            }

            /// Every name, comma-separated (for help and error texts).
            pub fn names() -> String {
                Self::ALL.iter().map(|v| v.name()).collect::<Vec<_>>().join(", ")
            }
        }

        impl std::str::FromStr for $ty {
            type Err = UnknownName;
            fn from_str(value: &str) -> Result<Self, UnknownName> {
                Self::ALL
                    .iter()
                    .copied()
                    .find(|v| v.name() == value)
                    .ok_or_else(|| UnknownName { what: $what, value: value.to_string(), known: Self::names() })
            }
        }

        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

names! {
    /// The tasks the actors simulate (docs/tasks.md). Their scenes, success tests and scripted
    /// controllers are the actor's (`praxis_actor::tasks`); what crosses process
    /// boundaries is [`Task::info`].
    pub enum Task("task") {
        Reach = "reach",
        SlipperyPush = "slippery_push",
        TableCleanup = "table_cleanup",
        PyramidStack = "pyramid_stack",
        ComplexHook = "complex_hook",
        SnakeGather = "snake_gather",
        AntGather = "ant_gather",
    }
}

names! {
    /// Task variants: where demonstrations come from, and the physically modified ones
    /// skills must be refined on (docs/tasks.md).
    pub enum Variant("variant") {
        Source = "source",
        /// Praxis's first shift: the DSR paper's change, with pyramid_stack also at a 40 Hz
        /// control rate; the fresh-seed records ran it.
        Downstream = "downstream",
        /// The DSR paper's shift (its Appendix D.2, and ReSkill's code where that is more
        /// precise), and nothing else.
        Paper = "paper",
    }
}

impl Variant {
    /// Whether this is one of the physically modified variants.
    pub fn shifted(self) -> bool {
        self != Variant::Source
    }
}

names! {
    /// The demonstration datasets of the scripted controllers (one per robot setup).
    pub enum Dataset("dataset") {
        /// Block manipulation: the source variants of slippery_push, table_cleanup, pyramid_stack.
        Block = "block",
        /// Hook use: complex_hook's source variant.
        Hook = "hook",
    }
}

names! {
    /// The learning algorithms (docs/algorithms.md, DSR and the table). The learner's `algo` module maps each
    /// to its implementation.
    pub enum Algo("algo") {
        Dsr = "dsr",
        NoRefinement = "no_refinement",
        DirectRefinement = "direct_refinement",
        Reskill = "reskill",
        Spirl = "spirl",
        Ppo = "ppo",
        PpoBc = "ppo_bc",
        PpoBcDagger = "ppo_bc_dagger",
        Hippo = "hippo",
        Multires = "multires",
        MultiresDsr = "multires_dsr",
        Dapg = "dapg",
        Sac = "sac",
        SpirlSac = "spirl_sac",
        SkillCritic = "skill_critic",
    }
}

/// How an algorithm acts, which decides the actor's loop and the segment layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// A flat policy on primitive actions: a Gaussian (`ppo`, `ppo_bc`, `ppo_bc_dagger`,
    /// `dapg`) or a tanh-squashed Gaussian (`sac`); its weight blob says which.
    Flat,
    /// A high-level policy over the skills file's latents, its decoder and a refinement
    /// per algo; one segment is one skill of H = `segment_steps` steps (DSR and its
    /// baselines), or, choosing among several resolutions, one chosen skill of its own
    /// horizon H_c ≤ `segment_steps` (`multires`, `multires_dsr`).
    Skill,
    /// HiPPO: a manager over latents and a trained skill policy; one segment is one
    /// commitment of a (random) period of at most `segment_steps` steps.
    Hippo,
}

names! {
    /// Objectives of the residual PPO (docs/algorithms.md, DSR).
    #[derive(Default)]
    pub enum SkillObjective("skill objective") {
        /// Per-step rewards with γ = γ̃^(1/H) (DSR appendix D.1).
        #[default]
        PerStep = "per_step",
        /// Each skill its own rollout, its last reward shaped with γ̃ R̃ (DSR Fig. 3).
        Segment = "segment",
    }
}

/// What every process knows of a task: the dimensions fixed by its observation layout
/// (the frame layout depends on them), its time limit and its demonstrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskInfo {
    pub task: Task,
    pub name: &'static str,
    pub obs_dim: usize,
    /// The observation's first `proprio_dim` entries are the robot's own state (gripper
    /// position and velocity, and the fingers' opening and velocity where it has fingers);
    /// the rest is the task's (objects, goal). HiPPO's bottleneck shows its skills only these.
    pub proprio_dim: usize,
    pub act_dim: usize,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: u32,
    /// The dataset of the task's source variant, if it has demonstrations.
    pub dataset: Option<Dataset>,
    pub reward: Reward,
}

/// What a task rewards, which decides its reward range and what its tables report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reward {
    /// Success alone: 1 on the step it happens (the episode ends there), 0 on every other.
    /// Tables report the success rate.
    Success,
    /// Gather's: +1 per apple and −1 per bomb collected on the step, or the dying cost on
    /// the step the robot falls. The episode has no success; tables report the mean return.
    Gather,
}

/// Gather's defaults (HiPPO's arena, rllab's `GatherEnv`): apples, bombs, the arena's
/// extent and the reward of a fall.
pub const GATHER_APPLES: u32 = 8;
pub const GATHER_BOMBS: u32 = 8;
pub const GATHER_ACTIVITY_RANGE: f64 = 6.0;
pub const GATHER_DYING_COST: f32 = -10.0;

/// A Gather task's robot's bodies and actuated joints, as its model file counts them (the
/// snake's 5 links and 4 hinges; the ant's torso, four fixed leg capsules, four thighs and
/// four shins, and 8 leg joints); `None` for a task that is not Gather. What
/// `env.scaled_bodies` and `env.damped_joints` count.
pub fn gather_robot_parts(task: Task) -> Option<(u64, u64)> {
    match task {
        Task::SnakeGather => Some((5, 4)),
        Task::AntGather => Some((13, 8)),
        _ => None,
    }
}

/// The cells of Gather's grid of extent `activity_range` A an object may take: the even
/// points {2k : k ∈ [−⌊A/2⌋, ⌊A/2⌋)}² but the origin (the actor's `GatherParams::cells`
/// lists them).
pub fn gather_cells(activity_range: f64) -> u64 {
    let side = 2 * (activity_range / 2.0).floor().max(0.0) as u64;
    (side * side).saturating_sub(1)
}

impl TaskInfo {
    /// Whether an episode of the task can succeed (and its tables report success rates).
    pub fn has_success(&self) -> bool {
        self.reward == Reward::Success
    }

    /// The range of one step's reward with `apples` and `bombs` in the arena (Gather's
    /// counts; ignored by success tasks, whose reward is in {0, 1}).
    pub fn reward_range(&self, apples: u32, bombs: u32) -> (f32, f32) {
        match self.reward {
            Reward::Success => (0.0, 1.0),
            Reward::Gather => ((-(bombs as f32)).min(GATHER_DYING_COST), apples as f32),
        }
    }
}

/// The task table, in [`Task::ALL`] order (a demonstration's `task_id` indexes it).
pub const TASKS: &[TaskInfo] = &[
    TaskInfo {
        task: Task::Reach,
        name: "reach",
        obs_dim: 12,
        proprio_dim: 6,
        act_dim: 4,
        max_episode_steps: 50,
        dataset: None,
        reward: Reward::Success,
    },
    TaskInfo {
        task: Task::SlipperyPush,
        name: "slippery_push",
        obs_dim: 25,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 100,
        dataset: Some(Dataset::Block),
        reward: Reward::Success,
    },
    TaskInfo {
        task: Task::TableCleanup,
        name: "table_cleanup",
        obs_dim: 25,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 50,
        dataset: Some(Dataset::Block),
        reward: Reward::Success,
    },
    TaskInfo {
        task: Task::PyramidStack,
        name: "pyramid_stack",
        obs_dim: 25,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 50,
        dataset: Some(Dataset::Block),
        reward: Reward::Success,
    },
    TaskInfo {
        task: Task::ComplexHook,
        name: "complex_hook",
        obs_dim: 43,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 100,
        dataset: Some(Dataset::Hook),
        reward: Reward::Success,
    },
    // rllab's snake in HiPPO's Gather: 12 of proprioception (qpos[2:] and qvel), then 10
    // apple and 10 bomb sensor bins; HiPPO's horizon of 8000 steps.
    TaskInfo {
        task: Task::SnakeGather,
        name: "snake_gather",
        obs_dim: 32,
        proprio_dim: 12,
        act_dim: 4,
        max_episode_steps: 8000,
        dataset: None,
        reward: Reward::Gather,
    },
    // rllab's ant (gear 30) in HiPPO's Gather: 27 of proprioception (qpos[2:] and qvel),
    // then the sensor bins; HiPPO's horizon of 5000 steps.
    TaskInfo {
        task: Task::AntGather,
        name: "ant_gather",
        obs_dim: 47,
        proprio_dim: 27,
        act_dim: 8,
        max_episode_steps: 5000,
        dataset: None,
        reward: Reward::Gather,
    },
];

impl Task {
    pub fn info(self) -> TaskInfo {
        TASKS[self.index()]
    }

    /// Position in the task table (a demonstration's `task_id`).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The variants the task has: `reach` has only `source`.
    pub fn variants(self) -> &'static [Variant] {
        match self {
            // Reach has no physics to change; Gather's changes are `[env]` overrides (Table 1).
            Task::Reach | Task::SnakeGather | Task::AntGather => &[Variant::Source],
            _ => Variant::ALL,
        }
    }
}

impl Dataset {
    /// The tasks whose source-variant demonstrations it holds, in episode order.
    pub fn tasks(self) -> Vec<Task> {
        Task::ALL.iter().copied().filter(|t| t.info().dataset == Some(self)).collect()
    }

    /// The task of episode `index` (episodes cycle through [`Dataset::tasks`]).
    pub fn task_of(self, index: u64) -> Task {
        let tasks = self.tasks();
        tasks[(index % tasks.len() as u64) as usize]
    }

    /// The observation width every task of the dataset shares.
    pub fn obs_dim(self) -> usize {
        self.tasks()[0].info().obs_dim
    }
}

/// How a skill-based algorithm's low level acts on the decoder's action a_dec (the
/// `low` of a skill-based weight blob's `hier` section).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LowMode {
    /// a = a_dec + α â, â ~ π_res(· | s, z, a_dec).
    Residual,
    /// a ~ N(tanh(decoder(s, z)), σ²), the decoder trained.
    Direct,
    /// a = a_dec.
    Fixed,
}

/// What the refinement's weight α follows in a residual algo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Weight {
    /// α = S(RND error) of the (s, z) pair, with an RND predictor trained on the epoch's
    /// pairs (DSR).
    Novelty,
    /// ReSkill's schedule over the run's env steps.
    Schedule,
    /// α = 0: no residual, or none weighed in.
    Zero,
}

/// A skill-based algorithm as data: DSR, its ablations and baselines differ only in these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkillVariant {
    pub low: LowMode,
    pub weight: Weight,
    /// SPiRL's penalty of π_h's divergence from the skill prior, its coefficient adapted
    /// to a target KL.
    pub prior_penalty: bool,
}

impl SkillVariant {
    /// Whether a run of this variant reads field `field` of `[dsr]`, the section the skill
    /// algos share; `multires` whether it chooses among several resolutions.
    pub fn reads_dsr(self, field: &str, multires: bool) -> bool {
        match field {
            "alpha_max" | "rnd_k" | "rnd_c" | "rnd_rounds" | "rnd_learning_rate" => self.weight == Weight::Novelty,
            "reskill_k" | "reskill_c" | "reskill_workers" => self.weight == Weight::Schedule,
            "spirl_target_kl" | "spirl_kl_coef" => self.prior_penalty,
            "skill_objective" | "low_init_log_std" => self.low != LowMode::Fixed,
            "reference_horizon" => multires,
            _ => true,
        }
    }
}

/// What a run of an algorithm learns from beyond its own env steps, and so which part of
/// a skills file it takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnsFrom {
    /// Nothing: `ppo`, HiPPO from scratch (adapting, HiPPO takes the skills).
    EnvSteps,
    /// The skills extracted from the demonstrations.
    Skills,
    /// The task's behaviour-cloned policy (`bc/<task>`).
    Clone,
    /// The clone after DAgger rounds labelled by the scripted controller (`bc_dagger/<task>`).
    DaggerClone,
    /// The clone, and a behaviour-cloning term on its demonstrations in every update.
    CloneAndDemos,
}

/// What every process knows of an algorithm, in the style of [`TASKS`]: how it acts, which
/// skills file it takes, what it learns from and which sections of the run config it
/// reads. What a run of it needs beyond this (its sections' run-dependent defaults, its
/// segment length, its checks) is its family's setup (`config::setup`), and its update
/// is its learner module's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AlgoInfo {
    pub algo: Algo,
    /// Its acting shape.
    pub family: Family,
    /// Whether it chooses among skills of several temporal resolutions: it takes a
    /// multi-resolution skills file (`praxis pretrain --horizons`), every other
    /// skill-based algo a one-resolution one.
    pub multires: bool,
    pub learns_from: LearnsFrom,
    /// The config sections it reads (beyond `[env]`, which every task's actors read). A
    /// spec that sets a field of another section is refused, naming both.
    pub sections: &'static [&'static str],
    /// How a skill-based algo refines its skills (`None` outside [`Family::Skill`]).
    pub skill: Option<SkillVariant>,
}

/// The skill variants of the table below, by what they refine with.
const RESIDUAL_RND: SkillVariant = SkillVariant { low: LowMode::Residual, weight: Weight::Novelty, prior_penalty: false };
const FIXED: SkillVariant = SkillVariant { low: LowMode::Fixed, weight: Weight::Zero, prior_penalty: false };
/// `[ppo]` and `[dsr]`: the skill algos' sections. `[dsr]` is shared by all seven; which
/// of its fields each reads follows from its variant ([`SkillVariant::reads_dsr`]).
const SKILL_SECTIONS: &[&str] = &["ppo", "dsr"];

/// The algorithm table, in [`Algo::ALL`] order.
pub const ALGOS: &[AlgoInfo] = &[
    AlgoInfo {
        algo: Algo::Dsr,
        family: Family::Skill,
        multires: false,
        learns_from: LearnsFrom::Skills,
        sections: SKILL_SECTIONS,
        skill: Some(RESIDUAL_RND),
    },
    AlgoInfo {
        algo: Algo::NoRefinement,
        family: Family::Skill,
        multires: false,
        learns_from: LearnsFrom::Skills,
        sections: SKILL_SECTIONS,
        skill: Some(FIXED),
    },
    AlgoInfo {
        algo: Algo::DirectRefinement,
        family: Family::Skill,
        multires: false,
        learns_from: LearnsFrom::Skills,
        sections: SKILL_SECTIONS,
        skill: Some(SkillVariant { low: LowMode::Direct, weight: Weight::Zero, prior_penalty: false }),
    },
    AlgoInfo {
        algo: Algo::Reskill,
        family: Family::Skill,
        multires: false,
        learns_from: LearnsFrom::Skills,
        sections: SKILL_SECTIONS,
        skill: Some(SkillVariant { low: LowMode::Residual, weight: Weight::Schedule, prior_penalty: false }),
    },
    AlgoInfo {
        algo: Algo::Spirl,
        family: Family::Skill,
        multires: false,
        learns_from: LearnsFrom::Skills,
        sections: SKILL_SECTIONS,
        skill: Some(SkillVariant { prior_penalty: true, ..FIXED }),
    },
    AlgoInfo { algo: Algo::Ppo, family: Family::Flat, multires: false, learns_from: LearnsFrom::EnvSteps, sections: &["ppo"], skill: None },
    AlgoInfo { algo: Algo::PpoBc, family: Family::Flat, multires: false, learns_from: LearnsFrom::Clone, sections: &["ppo"], skill: None },
    AlgoInfo {
        algo: Algo::PpoBcDagger,
        family: Family::Flat,
        multires: false,
        learns_from: LearnsFrom::DaggerClone,
        sections: &["ppo"],
        skill: None,
    },
    AlgoInfo {
        algo: Algo::Hippo,
        family: Family::Hippo,
        multires: false,
        learns_from: LearnsFrom::EnvSteps,
        sections: &["hippo"],
        skill: None,
    },
    AlgoInfo {
        algo: Algo::Multires,
        family: Family::Skill,
        multires: true,
        learns_from: LearnsFrom::Skills,
        sections: SKILL_SECTIONS,
        skill: Some(FIXED),
    },
    AlgoInfo {
        algo: Algo::MultiresDsr,
        family: Family::Skill,
        multires: true,
        learns_from: LearnsFrom::Skills,
        sections: SKILL_SECTIONS,
        skill: Some(RESIDUAL_RND),
    },
    AlgoInfo {
        algo: Algo::Dapg,
        family: Family::Flat,
        multires: false,
        learns_from: LearnsFrom::CloneAndDemos,
        sections: &["ppo", "dapg"],
        skill: None,
    },
    AlgoInfo { algo: Algo::Sac, family: Family::Flat, multires: false, learns_from: LearnsFrom::EnvSteps, sections: &["sac"], skill: None },
    // SAC over the skills' latent, the decoder fixed: the fixed skills' acting shape.
    AlgoInfo {
        algo: Algo::SpirlSac,
        family: Family::Skill,
        multires: false,
        learns_from: LearnsFrom::Skills,
        sections: &["sac"],
        skill: Some(FIXED),
    },
    // SAC on both levels, the decoder refined: direct refinement's acting shape.
    AlgoInfo {
        algo: Algo::SkillCritic,
        family: Family::Skill,
        multires: false,
        learns_from: LearnsFrom::Skills,
        sections: &["sac"],
        skill: Some(SkillVariant { low: LowMode::Direct, weight: Weight::Zero, prior_penalty: false }),
    },
];

/// The algo of a spec that names none, and of a task without demonstrations where a
/// default is chosen by the task ([`Algo::default_for`]).
pub const DEFAULT_ALGO: Algo = Algo::Ppo;

impl Algo {
    /// Its row of [`ALGOS`] (in declaration order, as [`Task::info`] reads [`TASKS`]).
    pub fn info(self) -> AlgoInfo {
        ALGOS[self as usize]
    }

    /// How it acts (see [`Family`]).
    pub fn family(self) -> Family {
        self.info().family
    }

    /// See [`AlgoInfo::multires`].
    pub fn is_multires(self) -> bool {
        self.info().multires
    }

    /// Whether it acts through a hierarchy (a high level choosing latents that a low level
    /// executes): every algo but those of [`Family::Flat`].
    pub fn is_hierarchical(self) -> bool {
        self.family() != Family::Flat
    }

    /// Whether a run of it reads `field` of config section `section`.
    pub fn reads(self, section: &str, field: &str) -> bool {
        let info = self.info();
        info.sections.contains(&section)
            && match (section, info.skill) {
                ("dsr", Some(variant)) => variant.reads_dsr(field, info.multires),
                // The skill algos' `[ppo]` is their high level's, whose MLPs keep one width.
                ("ppo", _) if matches!(field, "second_hidden" | "value_hidden") => info.family == Family::Flat,
                // `[sac]` is shared: the flat SAC tunes α to an entropy, the skill SACs to a
                // divergence from the prior.
                ("sac", skill) => match field {
                    "target_entropy_per_dim" => skill.is_none(),
                    "target_divergence" => skill.is_some(),
                    "low_target_divergence" | "low_log_std" | "warm_start_epochs" => skill.is_some_and(|v| v.low == LowMode::Direct),
                    _ => true,
                },
                _ => true,
            }
    }

    /// The algo a tool runs on `task` when none is named: the main job's where the task has
    /// demonstrations, [`DEFAULT_ALGO`] where it has none.
    pub fn default_for(task: Task) -> Algo {
        if task.info().dataset.is_some() { MAIN_JOB.algo } else { DEFAULT_ALGO }
    }
}

/// A named spec every client can ask for (`RunSpec.preset`): the task, variant, algo and
/// epochs it fills where a spec leaves them empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preset {
    pub name: &'static str,
    pub task: Task,
    pub variant: Variant,
    pub algo: Algo,
    pub epochs: u32,
    pub doc: &'static str,
}

/// The main job: DSR refining the block skills on the paper's slippery_push for
/// 2 048 000 env steps (500 epochs of 4096), which leave every seed measured room above
/// 80 % (docs/defaults.md).
pub const MAIN_JOB: Preset = Preset {
    name: "main_job",
    task: Task::SlipperyPush,
    variant: Variant::Paper,
    algo: Algo::Dsr,
    epochs: 500,
    doc: "DSR on the paper's slippery_push, 500 epochs: what `praxis train` runs with no task, algo or preset",
};

/// Every preset.
pub const PRESETS: &[Preset] = &[MAIN_JOB];

impl std::str::FromStr for Preset {
    type Err = UnknownName;

    /// The preset of `name`; an unknown one is answered with every known name.
    fn from_str(name: &str) -> Result<Preset, UnknownName> {
        PRESETS.iter().copied().find(|p| p.name == name).ok_or_else(|| UnknownName {
            what: "preset",
            value: name.to_string(),
            known: PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
        })
    }
}

/// A named variant of an algorithm: the algo with overrides of its settings, under a name
/// of its own (a paper's ablation or mode), as a benchmark arm names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NamedVariant {
    pub name: &'static str,
    pub algo: Algo,
    /// `section.field=value` overrides, as `--set` takes them.
    pub sets: &'static [&'static str],
    pub doc: &'static str,
}

/// Every named variant.
pub const NAMED_VARIANTS: &[NamedVariant] = &[
    NamedVariant {
        name: "hippo_fixed_p",
        algo: Algo::Hippo,
        sets: &["hippo.random_period=false"],
        doc: "the HiPPO paper's fixed period p = 10",
    },
    NamedVariant {
        name: "hippo_no_skill_baseline",
        algo: Algo::Hippo,
        sets: &["hippo.skill_baseline=false"],
        doc: "the HiPPO paper's Fig. 3 ablation: the skills' baseline V(s), not V(s, z, t_rem)",
    },
    NamedVariant { name: "hippo_adapt", algo: Algo::Hippo, sets: &["hippo.latents=0"], doc: "HiPPO adapting the extracted skills" },
    NamedVariant { name: "hippo_adapt_fixed_p", algo: Algo::Hippo, sets: &["hippo.latents=0", "hippo.random_period=false"], doc: "both" },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_ones_list_the_known() {
        for &task in Task::ALL {
            assert_eq!(task.name().parse::<Task>(), Ok(task));
            assert_eq!(task.info().task, task, "the table is in Task::ALL order");
            assert_eq!(task.info().name, task.name());
        }
        for &algo in Algo::ALL {
            assert_eq!(algo.to_string().parse::<Algo>(), Ok(algo));
        }
        let err = "fly".parse::<Task>().unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown task \"fly\"; known: reach, slippery_push, table_cleanup, pyramid_stack, complex_hook, snake_gather, ant_gather"
        );
        assert_eq!(serde_json::to_string(&SkillObjective::PerStep).unwrap(), "\"per_step\"");
        assert_eq!(serde_json::from_str::<Algo>("\"ppo_bc\"").unwrap(), Algo::PpoBc);
        let err = serde_json::from_str::<Variant>("\"upstream\"").unwrap_err().to_string();
        assert!(err.contains("upstream") && err.contains("downstream"), "{err}");
    }

    #[test]
    fn datasets_hold_their_tasks_and_algos_their_needs() {
        assert_eq!(Dataset::Block.tasks(), [Task::SlipperyPush, Task::TableCleanup, Task::PyramidStack]);
        assert_eq!(Dataset::Hook.tasks(), [Task::ComplexHook]);
        assert_eq!(Dataset::Block.task_of(4), Task::TableCleanup);
        assert_eq!((Dataset::Block.obs_dim(), Dataset::Hook.obs_dim()), (25, 43));
        assert_eq!(Task::Reach.info().dataset, None);
        assert!(Algo::Dsr.is_hierarchical() && !Algo::PpoBc.is_hierarchical());
        assert!(Algo::Hippo.reads("hippo", "clip") && !Algo::Hippo.reads("ppo", "clip") && Algo::Dapg.reads("dapg", "bc_weight"));
        assert!(
            Algo::Ppo.reads("ppo", "second_hidden") && Algo::Dapg.reads("ppo", "value_hidden") && !Algo::Dsr.reads("ppo", "second_hidden")
        );
        assert!(Algo::Dsr.reads("dsr", "rnd_k") && !Algo::Reskill.reads("dsr", "rnd_k") && Algo::Reskill.reads("dsr", "reskill_c"));
        assert!(!Algo::NoRefinement.reads("dsr", "low_init_log_std") && Algo::Spirl.reads("dsr", "spirl_target_kl"));
        assert!(Algo::Multires.reads("dsr", "reference_horizon") && !Algo::Dsr.reads("dsr", "reference_horizon"));
        assert!(Algo::Sac.reads("sac", "target_entropy_per_dim") && !Algo::Sac.reads("sac", "target_divergence"));
        assert!(Algo::SpirlSac.reads("sac", "target_divergence") && !Algo::SpirlSac.reads("sac", "target_entropy_per_dim"));
        assert!(!Algo::SpirlSac.reads("dsr", "alpha_max") && !Algo::SpirlSac.reads("ppo", "clip"));
        assert!(Algo::SkillCritic.reads("sac", "warm_start_epochs") && !Algo::SpirlSac.reads("sac", "low_log_std"));
        assert_eq!((Algo::default_for(Task::Reach), Algo::default_for(Task::TableCleanup)), (DEFAULT_ALGO, MAIN_JOB.algo));
        assert_eq!("main_job".parse::<Preset>(), Ok(MAIN_JOB));
        assert!("nightly".parse::<Preset>().unwrap_err().to_string().contains("known: main_job"));
        for variant in NAMED_VARIANTS {
            assert!(
                variant.sets.iter().all(|s| variant.algo.reads(s.split(['.', '=']).next().unwrap(), s.split(['.', '=']).nth(1).unwrap()))
            );
        }
        for (info, &algo) in ALGOS.iter().zip(Algo::ALL) {
            assert_eq!(info.algo, algo, "ALGOS is in Algo::ALL order");
        }
        assert_eq!([Algo::Ppo.family(), Algo::Spirl.family(), Algo::Hippo.family()], [Family::Flat, Family::Skill, Family::Hippo]);
        assert!(Algo::Hippo.is_hierarchical());
        assert!(Algo::Multires.family() == Family::Skill);
        for info in ALGOS {
            assert_eq!(info.skill.is_some(), info.family == Family::Skill, "{}: a skill variant exactly for the skill family", info.algo);
        }
        assert!(Algo::Multires.is_multires() && !Algo::Dsr.is_multires());
        assert_eq!(Task::Reach.variants(), [Variant::Source]);
        assert_eq!(Task::SnakeGather.info().reward_range(GATHER_APPLES, GATHER_BOMBS), (-10.0, 8.0));
        assert_eq!(Task::SnakeGather.info().reward_range(3, 12), (-12.0, 3.0));
        assert_eq!(Task::Reach.info().reward_range(3, 12), (0.0, 1.0));
        assert!(!Task::SnakeGather.info().has_success() && Task::ComplexHook.info().has_success());
    }

    #[test]
    fn gather_cells_count_the_grid_but_its_origin() {
        // A = 6: {−6, −4, …, 4}², 36 points, less the origin.
        assert_eq!(gather_cells(6.0), 35);
        assert_eq!(gather_cells(7.9), 35);
        assert_eq!((gather_cells(2.0), gather_cells(1.0), gather_cells(10.0)), (3, 0, 99));
    }
}
