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
