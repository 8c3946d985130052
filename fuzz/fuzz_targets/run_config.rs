//! A run directory's config.toml (read by the learner, the actors, the coordinator's
//! rediscovery, evaluation and rendering): every text is a config or an error, validation
//! never panics, and a valid config round-trips through TOML.
#![no_main]

use libfuzzer_sys::fuzz_target;
use praxis_proto::config::RunConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(config) = RunConfig::from_toml(text) else { return };
    if config.validate().is_ok() {
        let _ = config.patience(1.0);
        let _ = config.quota_env_steps();
        assert_eq!(RunConfig::from_toml(&config.to_toml()).as_ref(), Ok(&config), "a valid config round-trips");
    }
});
