//! `metrics.csv`: one row per epoch, fixed columns then every namespaced scalar in name order.

use std::io::Write;
use std::path::PathBuf;

use praxis_proto::report::EpochReport;

const FIXED: &[&str] = &[
    "epoch",
    "policy_version",
    "total_env_steps",
    "env_steps",
    "actor_reported_steps",
    "segments_accepted",
    "rejected_stale",
    "rejected_malformed",
    "episodes",
    "success_rate",
    "episodic_return",
    "episode_length",
];

/// Appends epoch rows; writes the header with the first row.
pub struct MetricsCsv {
    path: PathBuf,
    columns: Option<Vec<String>>,
}

impl MetricsCsv {
    pub fn new(path: PathBuf) -> Self {
        Self { path, columns: None }
    }

    /// Continues an existing file (a resumed run): keeps its header and drops any row of an
    /// epoch after `last_epoch` (written after the checkpoint it resumes from).
    pub fn resume(path: PathBuf, last_epoch: u32) -> std::io::Result<Self> {
        let Ok(text) = std::fs::read_to_string(&path) else { return Ok(Self::new(path)) };
        let mut lines = text.lines();
        let Some(header) = lines.next() else { return Ok(Self::new(path)) };
        let columns: Vec<String> = header.split(',').skip(FIXED.len()).map(str::to_string).collect();
        let kept: Vec<&str> =
            lines.filter(|l| l.split(',').next().and_then(|e| e.parse::<u32>().ok()).is_some_and(|e| e <= last_epoch)).collect();
        let mut out = String::from(header);
        out.push('\n');
        for line in kept {
            out.push_str(line);
            out.push('\n');
        }
        std::fs::write(&path, out)?;
        Ok(Self { path, columns: Some(columns) })
    }

    pub fn append(&mut self, report: &EpochReport) -> std::io::Result<()> {
        let mut file = std::fs::OpenOptions::new().create(true).append(true).open(&self.path)?;
        if self.columns.is_none() {
            let columns: Vec<String> = report.scalars.keys().cloned().collect();
            let header: Vec<String> = FIXED.iter().map(|s| s.to_string()).chain(columns.iter().cloned()).collect();
            writeln!(file, "{}", header.join(","))?;
            self.columns = Some(columns);
        }
        let fixed = [
            report.epoch.to_string(),
            report.policy_version.to_string(),
            report.total_env_steps.to_string(),
            report.env_steps.to_string(),
            report.actor_reported_steps.to_string(),
            report.segments_accepted.to_string(),
            report.rejected_stale.to_string(),
            report.rejected_malformed.to_string(),
            report.episodes.to_string(),
            report.success_rate.to_string(),
            report.episodic_return.to_string(),
            report.episode_length.to_string(),
        ];
        let columns = self.columns.as_ref().expect("columns should be set with the header");
        let scalars = columns.iter().map(|c| report.scalars.get(c).map_or_else(String::new, |v| v.to_string()));
        let row: Vec<String> = fixed.into_iter().chain(scalars).collect();
        writeln!(file, "{}", row.join(","))
    }
}
