//! The files in deploy/ are valid for the programs that read them.

use iceoryx2::prelude::*;

#[test]
fn the_deploy_iceoryx2_config_parses_with_iceoryx2() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/iceoryx2/iceoryx2.toml");
    let config = iceoryx2::config::Config::from_file(&FilePath::new(path.as_bytes()).unwrap())
        .expect("iceoryx2 should accept deploy/iceoryx2/iceoryx2.toml");
    assert_eq!(config.defaults.publish_subscribe.max_publishers, 20);
    assert_eq!(config.global.prefix.to_string(), "iox2_");
}

#[test]
fn the_systemd_unit_starts_the_coordinator_on_loopback() {
    let unit = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/systemd/praxis-coordinator.service")).unwrap();
    let exec = unit.lines().find(|l| l.starts_with("ExecStart=")).expect("an ExecStart line");
    assert!(exec.contains(" serve ") && exec.contains("--bind 127.0.0.1:"), "{exec}");
}
