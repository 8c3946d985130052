//! Praxis's tasks as a Python extension module, `praxis_envs._native`: the same Rust envs
//! the actors step (`praxis_actor::tasks::make_env_with`), with no second implementation.
//! The Gymnasium classes around it are the package's Python (`python/praxis_envs`).
//!
//! Arrays cross through the buffer protocol: Python allocates them (numpy, float32 and
//! uint8, C order) and hands their buffers in; the envs read actions from and write
//! observations, rewards and flags into that memory (a vector env with the GIL released
//! while its envs step). Every buffer's type, layout, length and separation from the
//! others is checked first, and a bad one is a `ValueError` naming it.

use praxis_actor::env::EpisodeEnd;
use praxis_actor::render::{Drawn, drawn_env};
use praxis_actor::tasks::make_env_with;
use praxis_proto::config::{EnvConfig, Task, Variant};
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::sync::Mutex;

/// A vector env's default envs per thread.
const ENVS_PER_THREAD: usize = 4;

/// The end code of a vector env's step that reset its env (next-step autoreset).
const AUTORESET: u8 = 5;

/// The most envs one vector env holds (a documented bound on what a caller can grow).
const MAX_ENVS: usize = 4096;

/// Why an episode ended, as the Python side reads it: 0 not ended, 1 success, 2 failure
/// (a fall), 3 finished (Gather's last object), 4 the time limit; a vector env's step that
/// reset the env instead is [`AUTORESET`].
fn end_code(end: Option<EpisodeEnd>) -> u8 {
    match end {
        None => 0,
        Some(EpisodeEnd::Success) => 1,
        Some(EpisodeEnd::Failure) => 2,
        Some(EpisodeEnd::Finished) => 3,
        Some(EpisodeEnd::TimeLimit) => 4,
    }
}

/// One env of a task: drawable where Praxis's renderer draws it, plain otherwise.
enum Inner {
    Drawn(Box<dyn Drawn>),
    Plain(Box<dyn praxis_actor::env::Env>),
}

impl Inner {
    /// The env of `task` in `variant` with `[env]` overrides for the episode seed `seed`,
    /// built as the actors build it.
    fn new(spec: &Spec, seed: u64) -> Result<Self, String> {
        match drawn_env(spec.task, spec.variant, &spec.env, seed)? {
            Some(env) => Ok(Self::Drawn(env)),
            None => make_env_with(spec.task, spec.variant, &spec.env, seed).map(Self::Plain),
        }
    }

    fn env(&mut self) -> &mut dyn praxis_actor::env::Env {
        match self {
            Self::Drawn(e) => e.as_mut(),
            Self::Plain(e) => e.as_mut(),
        }
    }

    /// Simulated seconds per env step, where the env says (a drawn one does).
    fn step_s(&self) -> Option<f32> {
        match self {
            Self::Drawn(e) => Some(e.step_s()),
            Self::Plain(_) => None,
        }
    }

    /// A frame of the env as Praxis's renderer draws it; `None` for a task it does not.
    fn frame(&self) -> Option<praxis_actor::render::Image> {
        match self {
            Self::Drawn(e) => Some(e.frame()),
            Self::Plain(_) => None,
        }
    }
}

/// A task, its variant and its `[env]` overrides, validated as a run's are.
#[derive(Clone)]
struct Spec {
    task: Task,
    variant: Variant,
    env: EnvConfig,
    obs_dim: usize,
    act_dim: usize,
}

impl Spec {
    fn parse(task: &str, variant: &str, env_json: &str) -> PyResult<Self> {
        let task: Task =
            task.parse().map_err(|_| PyValueError::new_err(format!("task = {task:?}: not a task; one of {}", Task::names())))?;
        let variant: Variant =
            variant.parse().map_err(|_| PyValueError::new_err(format!("variant = {variant:?}: one of {}", Variant::names())))?;
        if !task.variants().contains(&variant) {
            let names: Vec<&str> = task.variants().iter().map(|v| v.name()).collect();
            return Err(PyValueError::new_err(format!("variant = {variant}: task {task} has {}", names.join(", "))));
        }
        let env: EnvConfig = serde_json::from_str(env_json).map_err(|e| PyValueError::new_err(format!("env: {e}")))?;
        env.check(task).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let info = task.info();
        Ok(Self { task, variant, env, obs_dim: info.obs_dim, act_dim: info.act_dim })
    }
}

/// A checked view of a Python buffer of `T`: C-contiguous, of `len` items, writable when
/// `write`. The memory stays the caller's; the pointer is valid while `buffer` lives.
struct View<T: pyo3::buffer::Element> {
    buffer: PyBuffer<T>,
    len: usize,
}

impl<T: pyo3::buffer::Element> View<T> {
    fn get(name: &str, object: &Bound<'_, PyAny>, len: usize, write: bool) -> PyResult<Self> {
        let buffer = PyBuffer::<T>::get(object).map_err(|e| PyValueError::new_err(format!("{name}: {e}")))?;
        if !buffer.is_c_contiguous() {
            return Err(PyValueError::new_err(format!("{name}: not C-contiguous")));
        }
        if write && buffer.readonly() {
            return Err(PyValueError::new_err(format!("{name}: read-only")));
        }
        if buffer.item_count() != len {
            return Err(PyValueError::new_err(format!("{name}: {} values, the envs take {len}", buffer.item_count())));
        }
        Ok(Self { buffer, len })
    }

    /// The bytes the buffer spans.
    fn span(&self) -> std::ops::Range<usize> {
        let start = self.buffer.buf_ptr() as usize;
        start..start + self.len * std::mem::size_of::<T>()
    }

    /// The memory, read-only.
    ///
    /// # Safety
    /// Nothing may write the buffer while the slice lives: the views of one call were
    /// checked apart ([`apart`]), and the Python classes call one method at a time.
    unsafe fn read(&self) -> &[T] {
        // SAFETY: the buffer was checked C-contiguous, of `len` items of `T`.
        unsafe { std::slice::from_raw_parts(self.buffer.buf_ptr().cast::<T>(), self.len) }
    }

    /// The memory, writable (checked not read-only).
    ///
    /// # Safety
    /// As [`View::read`], and nothing else may read it meanwhile.
    #[allow(clippy::mut_from_ref)]
    unsafe fn write(&self) -> &mut [T] {
        // SAFETY: the buffer was checked C-contiguous, writable, of `len` items of `T`.
        unsafe { std::slice::from_raw_parts_mut(self.buffer.buf_ptr().cast::<T>(), self.len) }
    }
}

/// Refuses buffers of one call that share memory (a view of another array passes every
/// other check), naming them: the envs write some while they read others.
fn apart(spans: &[(&str, std::ops::Range<usize>)]) -> PyResult<()> {
    for (i, (a, x)) in spans.iter().enumerate() {
        for (b, y) in &spans[i + 1..] {
            if x.start < y.end && y.start < x.end {
                return Err(PyValueError::new_err(format!("{a} and {b}: the same memory; pass separate arrays")));
            }
        }
    }
    Ok(())
}

/// Checks every action of a batch is finite, before any env steps (so a bad action leaves
/// every env as it was).
fn finite_actions(actions: &[f32], act_dim: usize) -> PyResult<()> {
    match actions.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(PyValueError::new_err(format!("action[{}][{}] = {}: not finite", i / act_dim, i % act_dim, actions[i]))),
        None => Ok(()),
    }
}

/// One env of a Praxis task (`praxis_envs.PraxisEnv` drives it). The env sits behind a
/// lock, as a Python object may be reached from any thread.
#[pyclass(module = "praxis_envs._native")]
struct Env {
    spec: Spec,
    inner: Mutex<Inner>,
}

/// The lock's content: a poisoned lock (a panic mid-step) leaves an env no one can trust.
fn locked<T>(lock: &Mutex<T>) -> PyResult<std::sync::MutexGuard<'_, T>> {
    lock.lock().map_err(|_| PyRuntimeError::new_err("the env panicked in an earlier call; make a new one"))
}

#[pymethods]
impl Env {
    /// `env_json` is the run spec's `[env]` as JSON (`{}` for the variant's values).
    #[new]
    fn new(task: &str, variant: &str, env_json: &str) -> PyResult<Self> {
        let spec = Spec::parse(task, variant, env_json)?;
        let inner = Mutex::new(Inner::new(&spec, 0).map_err(PyValueError::new_err)?);
        Ok(Self { spec, inner })
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim
    }

    #[getter]
    fn act_dim(&self) -> usize {
        self.spec.act_dim
    }

    /// Simulated seconds per env step of a drawn env (its frame rate), else `None`.
    #[getter]
    fn step_s(&self) -> PyResult<Option<f32>> {
        Ok(locked(&self.inner)?.step_s())
    }

    /// A new episode. With `seed`, the env is rebuilt for that episode seed (Praxis's own
    /// episode of that seed, bit for bit); without, the next episode of its random stream.
    #[pyo3(signature = (obs, seed=None))]
    fn reset(&mut self, obs: &Bound<'_, PyAny>, seed: Option<u64>) -> PyResult<()> {
        let out = View::<f32>::get("obs", obs, self.spec.obs_dim, true)?;
        let mut inner = locked(&self.inner)?;
        if let Some(seed) = seed {
            *inner = Inner::new(&self.spec, seed).map_err(PyValueError::new_err)?;
        }
        // SAFETY: one buffer, written here only, with the GIL held.
        inner.env().reset(unsafe { out.write() });
        Ok(())
    }

    /// One env step: reads `action`, writes the next observation into `obs`; returns
    /// (reward, end code).
    fn step(&mut self, action: &Bound<'_, PyAny>, obs: &Bound<'_, PyAny>) -> PyResult<(f32, u8)> {
        let action = View::<f32>::get("action", action, self.spec.act_dim, false)?;
        let out = View::<f32>::get("obs", obs, self.spec.obs_dim, true)?;
        apart(&[("action", action.span()), ("obs", out.span())])?;
        // SAFETY: the two buffers are apart, and used here only, with the GIL held.
        let (action, out) = unsafe { (action.read(), out.write()) };
        finite_actions(action, self.spec.act_dim)?;
        let outcome = locked(&self.inner)?.env().step(action, out).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok((outcome.reward, end_code(outcome.end)))
    }

    /// The env as Praxis's renderer draws it: (height, width, RGB bytes), or `None` for a
    /// task it does not draw (reach, and any env with repeated actions).
    fn render(&self) -> PyResult<Option<(usize, usize, Vec<u8>)>> {
        Ok(locked(&self.inner)?.frame().map(|image| (image.height, image.width, image.pixels)))
    }
}

/// N envs of one task stepped together, with Gymnasium's next-step autoreset
/// (`praxis_envs.PraxisVectorEnv` drives it). The envs are cut into `threads` contiguous
/// shards: the calling thread steps the first, and a worker thread owns each other one
/// for the vector env's life (no thread is started per step).
#[pyclass(module = "praxis_envs._native")]
struct VecEnv {
    spec: Spec,
    stepper: Mutex<Stepper>,
    /// Why an earlier call failed mid-way (a physics failure or a panic in some env): the
    /// envs are then at different steps, and the vector env refuses further calls.
    failed: Mutex<Option<String>>,
    num_envs: usize,
    threads: usize,
}

/// Envs `first..first + envs.len()` of a vector env, stepped by one thread.
struct Shard {
    spec: Spec,
    first: usize,
    envs: Vec<Inner>,
    /// Each env's last step ended its episode: its next step resets it instead.
    pending_reset: Vec<bool>,
}

/// Raw pointers into the caller's arrays, shared by the stepping threads, each of which
/// touches only its own envs' rows.
#[derive(Clone, Copy)]
struct Rows {
    actions: *const f32,
    obs: *mut f32,
    rewards: *mut f32,
    ends: *mut u8,
}

// SAFETY: the rows the threads touch are disjoint, and the caller keeps the arrays alive
// until every thread has reported the job done.
unsafe impl Send for Rows {}
unsafe impl Sync for Rows {}

/// What a shard is asked to do: one step, or a reset (env i rebuilt for `seeds[i]` where
/// given) into `rows.obs`.
#[derive(Clone)]
enum Job {
    Step(Rows),
    Reset(Rows, std::sync::Arc<Vec<Option<u64>>>),
}

impl Shard {
    /// Runs `job` on this shard's envs; the first error.
    fn run(&mut self, job: &Job) -> Result<(), String> {
        let (od, ad) = (self.spec.obs_dim, self.spec.act_dim);
        for (k, (env, pending)) in self.envs.iter_mut().zip(self.pending_reset.iter_mut()).enumerate() {
            let i = self.first + k;
            match job {
                Job::Reset(rows, seeds) => {
                    if let Some(seed) = seeds[i] {
                        *env = Inner::new(&self.spec, seed)?;
                    }
                    // SAFETY: row i of the observations belongs to env i alone.
                    env.env().reset(unsafe { std::slice::from_raw_parts_mut(rows.obs.add(i * od), od) });
                    *pending = false;
                }
                Job::Step(rows) => {
                    // SAFETY: row i of each array belongs to env i alone, and the arrays are N rows.
                    let (action, obs, reward, end) = unsafe {
                        (
                            std::slice::from_raw_parts(rows.actions.add(i * ad), ad),
                            std::slice::from_raw_parts_mut(rows.obs.add(i * od), od),
                            &mut *rows.rewards.add(i),
                            &mut *rows.ends.add(i),
                        )
                    };
                    if *pending {
                        env.env().reset(obs);
                        (*reward, *end, *pending) = (0.0, AUTORESET, false);
                        continue;
                    }
                    let outcome = env.env().step(action, obs).map_err(|e| format!("env {i}: action: {e}"))?;
                    (*reward, *end) = (outcome.reward, end_code(outcome.end));
                    *pending = outcome.ended();
                }
            }
        }
        Ok(())
    }
}

/// A worker thread owning one shard: it runs each job it receives and reports.
struct Worker {
    jobs: std::sync::mpsc::Sender<Job>,
    done: std::sync::mpsc::Receiver<Result<(), String>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Worker {
    fn start(mut shard: Shard) -> Self {
        let (jobs, inbox) = std::sync::mpsc::channel::<Job>();
        let (report, done) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            // Ends when the vector env drops its sender.
            while let Ok(job) = inbox.recv() {
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| shard.run(&job)))
                    .unwrap_or_else(|_| Err("an env panicked".into()));
                if report.send(result).is_err() {
                    break;
                }
            }
        });
        Self { jobs, done, thread: Some(thread) }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing the job channel ends the thread's loop.
        let (closed, _) = std::sync::mpsc::channel();
        drop(std::mem::replace(&mut self.jobs, closed));
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The envs' shards: the first stepped by the calling thread, the others by workers
/// (while the caller steps its own, so it never idles waiting for them).
struct Stepper {
    own: Shard,
    workers: Vec<Worker>,
}

impl Stepper {
    /// Runs `job` on every env and waits for all; the first error.
    fn run(&mut self, job: Job) -> Result<(), String> {
        let stopped = || Err("a vector env worker has stopped".to_string());
        let sent: Vec<bool> = self.workers.iter().map(|w| w.jobs.send(job.clone()).is_ok()).collect();
        let own = self.own.run(&job);
        // Every worker that took the job is waited for, even after an error: they write the
        // caller's arrays, which must outlive their writes.
        let results: Vec<Result<(), String>> = self
            .workers
            .iter()
            .zip(sent)
            .map(|(w, sent)| if sent { w.done.recv().unwrap_or_else(|_| stopped()) } else { stopped() })
            .collect();
        std::iter::once(own).chain(results).collect()
    }
}

impl VecEnv {
    /// Runs `job` on every env with the GIL released; a failure marks the env failed.
    fn run(&self, py: Python<'_>, job: Job) -> PyResult<()> {
        let mut failed = locked(&self.failed)?;
        if let Some(why) = failed.as_ref() {
            return Err(PyRuntimeError::new_err(format!("the vector env failed earlier ({why}); make a new one")));
        }
        let mut stepper = locked(&self.stepper)?;
        let stepper = &mut *stepper;
        py.detach(|| stepper.run(job)).map_err(|why| {
            *failed = Some(why.clone());
            PyRuntimeError::new_err(why)
        })
    }
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task, variant, env_json, num_envs, threads=None))]
    fn new(task: &str, variant: &str, env_json: &str, num_envs: usize, threads: Option<usize>) -> PyResult<Self> {
        if num_envs == 0 || num_envs > MAX_ENVS {
            return Err(PyValueError::new_err(format!("num_envs = {num_envs}: from 1 to {MAX_ENVS}")));
        }
        let spec = Spec::parse(task, variant, env_json)?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        // By default a thread per 4 envs, up to the cores: handing a step to another thread
        // costs about as much as stepping a block task's env (bench gym: 2 envs on 2
        // threads ran slower than 1 env on 1).
        let threads = threads.unwrap_or((num_envs / ENVS_PER_THREAD).clamp(1, cores)).clamp(1, num_envs);
        let per_shard = num_envs.div_ceil(threads);
        let mut shards = Vec::new();
        for first in (0..num_envs).step_by(per_shard) {
            let count = per_shard.min(num_envs - first);
            let envs = (0..count).map(|_| Inner::new(&spec, 0)).collect::<Result<Vec<_>, _>>().map_err(PyValueError::new_err)?;
            shards.push(Shard { spec: spec.clone(), first, envs, pending_reset: vec![false; count] });
        }
        let threads = shards.len();
        let mut shards = shards.into_iter();
        let own = shards.next().expect("at least one env");
        let stepper = Stepper { own, workers: shards.map(Worker::start).collect() };
        Ok(Self { spec, stepper: Mutex::new(stepper), failed: Mutex::new(None), num_envs, threads })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// The threads that step the envs (the calling thread alone when 1).
    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    /// Resets every env, env i rebuilt for episode seed `seeds[i]` where given (`None`:
    /// its stream's next episode), into `obs` (`[N, obs_dim]`).
    fn reset(&mut self, py: Python<'_>, seeds: Vec<Option<u64>>, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.num_envs;
        if seeds.len() != n {
            return Err(PyValueError::new_err(format!("seeds: {} seeds for {n} envs", seeds.len())));
        }
        let out = View::<f32>::get("obs", obs, n * self.spec.obs_dim, true)?;
        // SAFETY: the view was checked for length; each env writes its own row.
        let rows = Rows {
            actions: std::ptr::null(),
            obs: unsafe { out.write() }.as_mut_ptr(),
            rewards: std::ptr::null_mut(),
            ends: std::ptr::null_mut(),
        };
        self.run(py, Job::Reset(rows, std::sync::Arc::new(seeds)))
    }

    /// One step of every env: reads `actions` (`[N, act_dim]`), writes `obs`
    /// (`[N, obs_dim]`), `rewards` (`[N]`, float32) and `ends` (`[N]`, uint8 end codes).
    /// An env whose previous step ended its episode is reset instead, its action ignored,
    /// its reward 0 and its end code [`AUTORESET`] (Gymnasium's next-step autoreset).
    fn step(
        &mut self,
        py: Python<'_>,
        actions: &Bound<'_, PyAny>,
        obs: &Bound<'_, PyAny>,
        rewards: &Bound<'_, PyAny>,
        ends: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let n = self.num_envs;
        let (od, ad) = (self.spec.obs_dim, self.spec.act_dim);
        let a = View::<f32>::get("actions", actions, n * ad, false)?;
        let o = View::<f32>::get("obs", obs, n * od, true)?;
        let r = View::<f32>::get("rewards", rewards, n, true)?;
        let e = View::<u8>::get("ends", ends, n, true)?;
        apart(&[("actions", a.span()), ("obs", o.span()), ("rewards", r.span()), ("ends", e.span())])?;
        // SAFETY: the views were checked for length and apart; each thread touches its
        // envs' rows only.
        let rows = unsafe {
            finite_actions(a.read(), ad)?;
            Rows { actions: a.read().as_ptr(), obs: o.write().as_mut_ptr(), rewards: r.write().as_mut_ptr(), ends: e.write().as_mut_ptr() }
        };
        self.run(py, Job::Step(rows))
    }
}

/// Every task as JSON: name, variants, observation and action sizes, the time limit,
/// whether it has success, and whether Praxis's renderer draws it.
#[pyfunction]
fn tasks() -> String {
    let rows: Vec<serde_json::Value> = Task::ALL
        .iter()
        .map(|&task| {
            let info = task.info();
            serde_json::json!({
                "name": task.name(),
                "variants": task.variants().iter().map(|v| v.name()).collect::<Vec<_>>(),
                "obs_dim": info.obs_dim,
                "act_dim": info.act_dim,
                "max_episode_steps": info.max_episode_steps,
                "has_success": info.has_success(),
                "drawn": task != Task::Reach,
            })
        })
        .collect();
    serde_json::Value::Array(rows).to_string()
}

/// The env seed of episode `episode` of `praxis evaluate --seed seed`.
#[pyfunction]
fn evaluation_seed(seed: u64, episode: u32) -> u64 {
    praxis_actor::evaluate::episode_seed(seed, episode)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_function(wrap_pyfunction!(tasks, m)?)?;
    m.add_function(wrap_pyfunction!(evaluation_seed, m)?)?;
    m.add("MAX_ENVS", MAX_ENVS)?;
    m.add("AUTORESET", AUTORESET)?;
    Ok(())
}
