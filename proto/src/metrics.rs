//! `metrics.csv`: one row per epoch, fixed columns then every namespaced scalar in name
//! order. The learner writes it ([`MetricsCsv`]); the coordinator (rediscovered runs), the
//! learning-curve plots and a resumed learner read it ([`read`]) — one format, one reader.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::report::EpochReport;

/// The columns every row starts with, in order; the scalars follow.
pub const FIXED: &[&str] = &[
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
        if !header.split(',').take(FIXED.len()).eq(FIXED.iter().copied()) {
            return Err(std::io::Error::other(format!("{}: the header does not start with {}", path.display(), FIXED.join(","))));
        }
        let columns: Vec<String> = header.split(',').skip(FIXED.len()).map(str::to_string).collect();
        // Rows of the checkpoint's epochs, whole: a row cut short by a crash or a full disk
        // (fewer fields than the header) is dropped with the rows after the checkpoint.
        let width = header.split(',').count();
        let kept: Vec<&str> = lines
            .filter(|l| l.split(',').count() == width)
            .filter(|l| l.split(',').next().and_then(|e| e.parse::<u32>().ok()).is_some_and(|e| e <= last_epoch))
            .collect();
        let mut out = String::from(header);
        out.push('\n');
        for line in kept {
            out.push_str(line);
            out.push('\n');
        }
        // Rewritten by rename, so a failure here leaves the old file whole; synced first,
        // so a power cut after the rename does not leave it empty.
        let tmp = path.with_extension("csv.tmp");
        crate::checkpoint::write_synced(&tmp, out.as_bytes())?;
        std::fs::rename(&tmp, &path)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            crate::checkpoint::sync_dir(dir)?;
        }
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
        writeln!(file, "{}", row.join(","))?;
        // On disk before the epoch's checkpoint is taken: a resume from it finds its row.
        file.sync_data()
    }
}

/// Reads every row of a metrics.csv written by [`MetricsCsv`]. Nothing is guessed: a
/// header that is not this format's, a row with another number of fields, or a value that
/// does not parse is an error naming the file, the row and the column. An empty scalar
/// cell (a scalar some epochs do not have) is left out of that row's `scalars`. A last
/// line without its newline is a row whose write was cut short (a killed learner) and is
/// not read. `contributing_actors` is not a column, so it comes back empty.
pub fn read(path: &Path) -> Result<Vec<EpochReport>, String> {
    read_with_header(path).map(|(_, rows)| rows)
}

/// [`read`], with the file's header (its column names) from the same read.
fn read_with_header(path: &Path) -> Result<(Vec<String>, Vec<EpochReport>), String> {
    let mut text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if !text.ends_with('\n') {
        text.truncate(text.rfind('\n').map_or(0, |i| i + 1));
    }
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or_else(|| format!("{}: empty", path.display()))?.split(',').collect();
    if header.len() < FIXED.len() || header[..FIXED.len()] != *FIXED {
        return Err(format!("{}: the header does not start with {}", path.display(), FIXED.join(",")));
    }
    let mut rows = Vec::new();
    for (index, line) in lines.enumerate() {
        let row = index + 2;
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != header.len() {
            return Err(format!("{}: row {row} has {} fields, the header {}", path.display(), fields.len(), header.len()));
        }
        let bad = |column: usize| format!("{}: row {row}, column {} = {:?}: not a number", path.display(), header[column], fields[column]);
        let int = |column: usize| fields[column].parse::<u64>().map_err(|_| bad(column));
        let float = |column: usize| fields[column].parse::<f64>().map_err(|_| bad(column));
        let small = |column: usize| fields[column].parse::<u32>().map_err(|_| bad(column));
        let mut scalars = std::collections::BTreeMap::new();
        for column in FIXED.len()..header.len() {
            if !fields[column].is_empty() {
                scalars.insert(header[column].to_string(), float(column)?);
            }
        }
        rows.push(EpochReport {
            epoch: small(0)?,
            policy_version: int(1)?,
            total_env_steps: int(2)?,
            env_steps: int(3)?,
            actor_reported_steps: int(4)?,
            segments_accepted: int(5)?,
            rejected_stale: int(6)?,
            rejected_malformed: int(7)?,
            episodes: small(8)?,
            success_rate: float(9)?,
            episodic_return: float(10)?,
            episode_length: float(11)?,
            contributing_actors: Vec::new(),
            scalars,
        });
    }
    Ok((header.iter().map(|c| c.to_string()).collect(), rows))
}

/// The most rows one [`page`] returns (GetMetrics' `max_rows`), so a response stays well
/// under a gRPC client's default 4 MiB limit with a few hundred columns.
pub const MAX_PAGE_ROWS: usize = 2000;

/// One page of a metrics.csv: the header's columns, each row's values in their order, and
/// whether more rows follow.
#[derive(Debug, Clone, PartialEq)]
pub struct Page {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
    pub more: bool,
}

/// One page of a metrics.csv as numbers (GetMetrics): the rows of the epochs after
/// `after_epoch`, at most `max_rows`. A value is NaN where the row has no such scalar.
pub fn page(path: &Path, after_epoch: u32, max_rows: usize) -> Result<Page, String> {
    let (columns, rows) = read_with_header(path)?;
    let mut later = rows.iter().filter(|row| row.epoch > after_epoch);
    let values = |row: &EpochReport| -> Vec<f64> {
        let fixed = [
            f64::from(row.epoch),
            row.policy_version as f64,
            row.total_env_steps as f64,
            row.env_steps as f64,
            row.actor_reported_steps as f64,
            row.segments_accepted as f64,
            row.rejected_stale as f64,
            row.rejected_malformed as f64,
            f64::from(row.episodes),
            row.success_rate,
            row.episodic_return,
            row.episode_length,
        ];
        let scalars = columns[FIXED.len().min(columns.len())..].iter().map(|c| row.scalars.get(c).copied().unwrap_or(f64::NAN));
        fixed.into_iter().chain(scalars).collect()
    };
    let rows: Vec<Vec<f64>> = later.by_ref().take(max_rows).map(values).collect();
    Ok(Page { more: later.next().is_some(), columns, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(epoch: u32, scalars: &[(&str, f64)]) -> EpochReport {
        EpochReport {
            epoch,
            policy_version: u64::from(epoch),
            env_steps: 4096,
            actor_reported_steps: 4096,
            total_env_steps: 4096 * u64::from(epoch),
            segments_accepted: 300,
            rejected_stale: 1,
            rejected_malformed: 2,
            episodes: 40,
            success_rate: 0.1 * f64::from(epoch),
            episodic_return: 1.0 / 3.0,
            episode_length: 42.5,
            contributing_actors: Vec::new(),
            scalars: scalars.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        }
    }

    #[test]
    fn rows_read_back_as_written_and_a_resume_drops_later_epochs() {
        let path = std::env::temp_dir().join(format!("praxis-metrics-{}.csv", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut writer = MetricsCsv::new(path.clone());
        let written: Vec<EpochReport> = (1..=3).map(|e| report(e, &[("charts/sps", 1e5 / 3.0), ("losses/kl", -0.0)])).collect();
        for row in &written {
            writer.append(row).unwrap();
        }
        assert_eq!(read(&path).unwrap(), written, "every value, bit for bit");
        MetricsCsv::resume(path.clone(), 2).unwrap().append(&report(3, &[("charts/sps", 7.0), ("losses/kl", 0.5)])).unwrap();
        let rows = read(&path).unwrap();
        assert_eq!(rows.iter().map(|r| r.epoch).collect::<Vec<_>>(), vec![1, 2, 3]);
        assert_eq!(rows[2].scalars["charts/sps"], 7.0);
        // A row cut short by a killed writer (no newline yet) is not a row.
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("4,4,16384,40");
        std::fs::write(&path, text).unwrap();
        assert_eq!(read(&path).unwrap().len(), 3);
        std::fs::remove_file(&path).unwrap();
    }

    /// A resume repairs a row cut short by a crash or a full disk — even one of an epoch
    /// the checkpoint covers, and even with a newline after it — by dropping it.
    #[test]
    fn a_resume_drops_a_truncated_row() {
        let path = std::env::temp_dir().join(format!("praxis-metrics-cut-{}.csv", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut writer = MetricsCsv::new(path.clone());
        for epoch in 1..=2 {
            writer.append(&report(epoch, &[("charts/sps", 5.0)])).unwrap();
        }
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("3,3,12288,4096,4096\n");
        std::fs::write(&path, text).unwrap();
        assert!(read(&path).is_err(), "the cut row is refused as it stands");
        MetricsCsv::resume(path.clone(), 3).unwrap().append(&report(3, &[("charts/sps", 6.0)])).unwrap();
        let rows = read(&path).unwrap();
        assert_eq!(rows.iter().map(|r| r.epoch).collect::<Vec<_>>(), vec![1, 2, 3]);
        assert_eq!(rows[2].scalars["charts/sps"], 6.0);
        assert!(!path.with_extension("csv.tmp").exists());
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_malformed_file_is_refused_naming_the_row_and_column() {
        let path = std::env::temp_dir().join(format!("praxis-metrics-bad-{}.csv", std::process::id()));
        let header = format!("{},charts/sps", FIXED.join(","));
        for (body, needle) in [
            (format!("{header}\n1,1,2,2,2,1,0,0,1,0.5,0.5,10,x\n"), "row 2, column charts/sps = \"x\""),
            (format!("{header}\n1,1,2,2,2,1,0,0,1,0.5,0.5\n"), "row 2 has 11 fields, the header 13"),
            (format!("{header}\n-1,1,2,2,2,1,0,0,1,0.5,0.5,10,3\n"), "column epoch"),
            ("epoch,steps\n1,2\n".to_string(), "the header does not start with"),
            (String::new(), "empty"),
            (header.clone(), "empty"),
        ] {
            std::fs::write(&path, &body).unwrap();
            let error = read(&path).unwrap_err();
            assert!(error.contains(needle) && error.contains(&path.display().to_string()), "{needle}: {error}");
        }
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_page_holds_the_rows_after_an_epoch_by_the_headers_columns_and_says_whether_more_follow() {
        let dir = std::env::temp_dir().join(format!("praxis-metrics-page-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.csv");
        let _ = std::fs::remove_file(&path);
        let mut csv = MetricsCsv::new(path.clone());
        for epoch in 1..=5u32 {
            let mut report =
                EpochReport { epoch, total_env_steps: 100 * u64::from(epoch), success_rate: 0.1 * f64::from(epoch), ..Default::default() };
            report.scalars.insert("charts/sps".into(), 10.0 * f64::from(epoch));
            csv.append(&report).unwrap();
        }
        let Page { columns, rows, more } = page(&path, 1, 2).unwrap();
        assert_eq!(&columns[..FIXED.len()], FIXED);
        assert_eq!(columns.last().map(String::as_str), Some("charts/sps"));
        assert_eq!(rows.len(), 2);
        assert!(more, "epochs 4 and 5 follow");
        assert_eq!((rows[0][0], rows[0][2], rows[0][9], rows[0][columns.len() - 1]), (2.0, 200.0, 0.2, 20.0));
        assert_eq!(rows[1][0], 3.0);
        let rest = page(&path, 3, 10).unwrap();
        assert_eq!((rest.rows.len(), rest.more), (2, false));
        assert!(page(&path, 5, 10).unwrap().rows.is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
