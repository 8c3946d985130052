//! A run's processes as the supervisor starts them: the command line and environment
//! of each, its log, a pidfd to signal it by, and how its end reads.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};

use tokio::process::{Child, Command};

/// Why a run's processes could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SuperviseError {
    #[error("run_dir {0} already holds a run")]
    RunDirInUse(PathBuf),
    #[error("io on {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("spawning {what}: {source}")]
    Spawn { what: String, source: std::io::Error },
}

/// How a process ended, in words.
pub fn describe_exit(status: &std::io::Result<ExitStatus>) -> String {
    match status {
        Ok(status) => match (status.code(), status.signal()) {
            (Some(code), _) => format!("exit code {code}"),
            (None, Some(signal)) => format!("killed by signal {signal}"),
            _ => "ended".to_string(),
        },
        Err(e) => format!("wait failed: {e}"),
    }
}

/// A pidfd of child `pid` (not yet reaped), or `None` where the kernel has none (< 5.3).
pub fn open_pidfd(pid: u32) -> Option<std::os::fd::OwnedFd> {
    use std::os::fd::FromRawFd;
    // SAFETY: pidfd_open(2) returns a new descriptor we own, or -1.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) };
    // SAFETY: a descriptor pidfd_open just returned, owned by nothing else.
    (fd >= 0).then(|| unsafe { std::os::fd::OwnedFd::from_raw_fd(fd as i32) })
}

/// Creates (or truncates) `path` for writing, owner-only, refusing to follow a symlink
/// planted where the file goes.
pub fn create_nofollow(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new().write(true).create(true).truncate(true).mode(0o600).custom_flags(libc::O_NOFOLLOW).open(path)
}

pub(crate) fn command(exe: &Path, args: &[String], log: &Path) -> Result<Command, SuperviseError> {
    let log_file = create_nofollow(log).map_err(|source| SuperviseError::Io { path: log.to_path_buf(), source })?;
    let mut command = Command::new(exe);
    // A run's processes need no credential of the coordinator's.
    command.args(args).stderr(Stdio::from(log_file)).kill_on_drop(true).env_remove("PRAXIS_TOKEN");
    // SAFETY: prctl and umask are async-signal-safe; the child gets SIGTERM if the
    // coordinator thread that spawned it dies, so a killed coordinator leaves no orphans.
    unsafe {
        command.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            // Every file a run's process creates (iceoryx2's shared memory among them, some
            // of which it creates 0666) is its owner's alone.
            libc::umask(0o077);
            Ok(())
        });
    }
    Ok(command)
}

/// 8 random hex digits from /dev/urandom (the clock and the pid if it cannot be read).
pub fn random_instance() -> String {
    let mut bytes = [0u8; 4];
    if std::fs::File::open("/dev/urandom").and_then(|mut f| std::io::Read::read_exact(&mut f, &mut bytes)).is_err() {
        bytes = (rand_suffix() ^ std::process::id()).to_le_bytes();
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A few bits that differ between resumes of one run (for log names).
pub(crate) fn rand_suffix() -> u32 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos())
}

pub(crate) fn spawn(mut command: Command, what: String) -> Result<Child, SuperviseError> {
    command.spawn().map_err(|source| SuperviseError::Spawn { what, source })
}

/// Starts incarnation `incarnation` of actor `actor_id` (its log is appended to); `resume`:
/// the actor continues from its state in the checkpoint the resumed learner starts from.
pub(crate) fn spawn_actor(exe: &Path, run_dir: &Path, actor_id: u32, incarnation: u32, resume: bool) -> Result<Child, SuperviseError> {
    let mut args = vec![
        "actor".into(),
        "--run-dir".into(),
        run_dir.display().to_string(),
        "--actor-id".into(),
        actor_id.to_string(),
        "--incarnation".into(),
        incarnation.to_string(),
    ];
    if resume {
        args.push("--resume".into());
    }
    let log = run_dir.join(format!("logs/actor-{actor_id}.log"));
    let log = if incarnation == 0 { log } else { run_dir.join(format!("logs/actor-{actor_id}.{incarnation}.log")) };
    let mut cmd = command(exe, &args, &log)?;
    cmd.stdin(Stdio::null()).stdout(Stdio::null());
    spawn(cmd, format!("actor {actor_id}"))
}

/// Sends `signal` to child `pid` through its pidfd, if it has one (a process that exited
/// meanwhile gets nothing, whoever has its pid now), else with kill(2).
pub fn signal_child(pid: u32, pidfd: Option<&std::os::fd::OwnedFd>, signal: libc::c_int) {
    use std::os::fd::AsRawFd;
    if pid == 0 {
        return;
    }
    match pidfd {
        // SAFETY: pidfd_send_signal(2) on a descriptor we own; no siginfo.
        Some(fd) => unsafe {
            libc::syscall(libc::SYS_pidfd_send_signal, fd.as_raw_fd(), signal, std::ptr::null::<libc::siginfo_t>(), 0);
        },
        // SAFETY: kill(2) with a pid of a child not yet reaped.
        None => unsafe {
            libc::kill(pid as libc::pid_t, signal);
        },
    }
}
