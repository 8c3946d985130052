//! A run's `config.toml`, written so that a crash or a race never leaves it cut or shared.

use std::path::Path;

use crate::process::rand_suffix;

/// Writes `config.toml` of `run_dir` durably: the text goes to a temporary file of its own
/// (created exclusively, owner-only, no link followed), is synced, and then replaces the
/// old one by rename (a resume) or is linked into place only if there is none (a fresh
/// run: two starts on one folder never both succeed, the loser gets `AlreadyExists`);
/// the folder is synced last. A crash at any point leaves the old file or the new one
/// whole, never a cut one.
pub(super) fn write_config(run_dir: &Path, text: &str, resume: bool) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let path = run_dir.join("config.toml");
    if resume {
        // What a rewrite killed before its rename left (a run resumes one launch at a time).
        for entry in std::fs::read_dir(run_dir)?.flatten() {
            if entry.file_name().to_str().is_some_and(|n| n.starts_with("config.toml.tmp-")) {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    let tmp = run_dir.join(format!("config.toml.tmp-{}-{:x}", std::process::id(), rand_suffix()));
    let written = (|| {
        let mut file = std::fs::OpenOptions::new().write(true).create_new(true).mode(0o600).custom_flags(libc::O_NOFOLLOW).open(&tmp)?;
        file.write_all(text.as_bytes())?;
        file.sync_all()?;
        config_fault_point(resume);
        if resume {
            return std::fs::rename(&tmp, &path);
        }
        match std::fs::hard_link(&tmp, &path) {
            // A file system without hard links: created in place, still exclusively.
            Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => {
                let mut file =
                    std::fs::OpenOptions::new().write(true).create_new(true).mode(0o600).custom_flags(libc::O_NOFOLLOW).open(&path)?;
                file.write_all(text.as_bytes())?;
                file.sync_all()
            }
            linked => linked,
        }
    })();
    let _ = std::fs::remove_file(&tmp);
    written?;
    praxis_proto::checkpoint::sync_dir(run_dir)
}

/// The durability test's fault: with `PRAXIS_FAULT_KILL_IN_CONFIG_REWRITE=1` the
/// coordinator SIGKILLs itself while a resume rewrites `config.toml`, after the new text
/// is on disk and before it replaces the old.
fn config_fault_point(resume: bool) {
    if resume && std::env::var("PRAXIS_FAULT_KILL_IN_CONFIG_REWRITE").is_ok_and(|v| v == "1") {
        // SAFETY: kill(2) of this process; it does not return.
        unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
    }
}
