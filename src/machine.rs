//! The machine a figure was measured on, recorded beside every benchmark figure.

use serde_json::json;

/// One line naming the machine, printed with every benchmark.
pub fn machine() -> serde_json::Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| info.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown".into());
    json!({"cores": praxis_coordinator::spec::available_cores(), "cpu": cpu})
}
