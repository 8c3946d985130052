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
    }
}

names! {
    /// Task variants: where demonstrations come from, and the physically modified one
    /// skills must be refined on.
    pub enum Variant("variant") {
        Source = "source",
        Downstream = "downstream",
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
    }
}

/// How an algorithm acts, which decides the actor's loop and the segment layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// A flat Gaussian policy on primitive actions (`ppo`, `ppo_bc`).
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
}

/// The task table, in [`Task::ALL`] order (a demonstration's `task_id` indexes it).
pub const TASKS: &[TaskInfo] = &[
    TaskInfo { task: Task::Reach, name: "reach", obs_dim: 12, proprio_dim: 6, act_dim: 4, max_episode_steps: 50, dataset: None },
    TaskInfo {
        task: Task::SlipperyPush,
        name: "slippery_push",
        obs_dim: 25,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 100,
        dataset: Some(Dataset::Block),
    },
    TaskInfo {
        task: Task::TableCleanup,
        name: "table_cleanup",
        obs_dim: 25,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 50,
        dataset: Some(Dataset::Block),
    },
    TaskInfo {
        task: Task::PyramidStack,
        name: "pyramid_stack",
        obs_dim: 25,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 50,
        dataset: Some(Dataset::Block),
    },
    TaskInfo {
        task: Task::ComplexHook,
        name: "complex_hook",
        obs_dim: 43,
        proprio_dim: 10,
        act_dim: 4,
        max_episode_steps: 100,
        dataset: Some(Dataset::Hook),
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
            Task::Reach => &[Variant::Source],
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

/// When an algorithm needs a skills file of `praxis pretrain`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NeedsSkills {
    Never,
    /// Every run (`ppo_bc` takes its behaviour-cloned policy from the file).
    Always,
    /// Only to adapt extracted skills, `hippo.latents = 0`; from scratch it draws its own.
    WhenAdapting,
}

/// What every process knows of an algorithm, in the style of [`TASKS`]: how it acts, which
/// skills file it takes and which section of the run config holds its own settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AlgoInfo {
    pub algo: Algo,
    pub family: Family,
    /// Whether it chooses among skills of several temporal resolutions: it takes a
    /// multi-resolution skills file (`praxis pretrain --horizons`), every other
    /// skill-based algo a one-resolution one.
    pub multires: bool,
    pub skills: NeedsSkills,
    /// The config section of its own settings beside `[ppo]`, which every algo reads
    /// (`[dsr]` for the skill family, `[hippo]`), if any.
    pub section: Option<&'static str>,
}

/// The algorithm table, in [`Algo::ALL`] order.
pub const ALGOS: &[AlgoInfo] = &[
    AlgoInfo { algo: Algo::Dsr, family: Family::Skill, multires: false, skills: NeedsSkills::Always, section: Some("dsr") },
    AlgoInfo { algo: Algo::NoRefinement, family: Family::Skill, multires: false, skills: NeedsSkills::Always, section: Some("dsr") },
    AlgoInfo { algo: Algo::DirectRefinement, family: Family::Skill, multires: false, skills: NeedsSkills::Always, section: Some("dsr") },
    AlgoInfo { algo: Algo::Reskill, family: Family::Skill, multires: false, skills: NeedsSkills::Always, section: Some("dsr") },
    AlgoInfo { algo: Algo::Spirl, family: Family::Skill, multires: false, skills: NeedsSkills::Always, section: Some("dsr") },
    AlgoInfo { algo: Algo::Ppo, family: Family::Flat, multires: false, skills: NeedsSkills::Never, section: None },
    AlgoInfo { algo: Algo::PpoBc, family: Family::Flat, multires: false, skills: NeedsSkills::Always, section: None },
    AlgoInfo { algo: Algo::PpoBcDagger, family: Family::Flat, multires: false, skills: NeedsSkills::Always, section: None },
    AlgoInfo { algo: Algo::Hippo, family: Family::Hippo, multires: false, skills: NeedsSkills::WhenAdapting, section: Some("hippo") },
    AlgoInfo { algo: Algo::Multires, family: Family::Skill, multires: true, skills: NeedsSkills::Always, section: Some("dsr") },
    AlgoInfo { algo: Algo::MultiresDsr, family: Family::Skill, multires: true, skills: NeedsSkills::Always, section: Some("dsr") },
    AlgoInfo { algo: Algo::Dapg, family: Family::Flat, multires: false, skills: NeedsSkills::Always, section: Some("dapg") },
];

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
    /// executes): every algo but the flat `ppo` and `ppo_bc`.
    pub fn is_hierarchical(self) -> bool {
        self.family() != Family::Flat
    }

    /// Whether a run of it with `hippo_latents` (the resolved `hippo.latents`, which only
    /// `hippo` reads) needs a skills file: the one place this rule is written.
    pub fn needs_skills(self, hippo_latents: u32) -> bool {
        match self.info().skills {
            NeedsSkills::Never => false,
            NeedsSkills::Always => true,
            NeedsSkills::WhenAdapting => hippo_latents == 0,
        }
    }
}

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
        assert_eq!(err.to_string(), "unknown task \"fly\"; known: reach, slippery_push, table_cleanup, pyramid_stack, complex_hook");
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
        assert!(Algo::PpoBc.needs_skills(6) && !Algo::Ppo.needs_skills(0) && !Algo::Hippo.needs_skills(6) && Algo::Hippo.needs_skills(0));
        for (info, &algo) in ALGOS.iter().zip(Algo::ALL) {
            assert_eq!(info.algo, algo, "ALGOS is in Algo::ALL order");
        }
        assert_eq!([Algo::Ppo.family(), Algo::Spirl.family(), Algo::Hippo.family()], [Family::Flat, Family::Skill, Family::Hippo]);
        assert!(Algo::Hippo.is_hierarchical());
        assert!(Algo::MultiresDsr.needs_skills(6) && Algo::Multires.family() == Family::Skill);
        assert!(Algo::Multires.is_multires() && !Algo::Dsr.is_multires());
        assert_eq!(Task::Reach.variants(), [Variant::Source]);
    }
}
