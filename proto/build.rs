//! Compiles `praxis/v1/*.proto` with the vendored protoc, so no system protoc is needed,
//! and writes the file-descriptor set that the reflection service serves.

use std::path::PathBuf;

fn prost_build_config() -> Result<tonic_prost_build::Config, Box<dyn std::error::Error>> {
    let mut config = tonic_prost_build::Config::new();
    config.protoc_executable(protoc_bin_vendored::protoc_bin_path()?);
    Ok(config)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    let mut config = tonic_prost_build::Config::new();
    config.protoc_executable(protoc_bin_vendored::protoc_bin_path()?);
    // The override messages are also the `[ppo]` / `[dsr]` / `[hippo]` tables of spec files (one list of
    // their keys: the .proto), so they deserialise from TOML.
    tonic_prost_build::configure()
        .type_attribute("praxis.v1.PpoOverrides", "#[derive(serde::Deserialize)]")
        .type_attribute("praxis.v1.DsrOverrides", "#[derive(serde::Deserialize)]")
        .type_attribute("praxis.v1.HippoOverrides", "#[derive(serde::Deserialize)]")
        .type_attribute("praxis.v1.EnvOverrides", "#[derive(serde::Deserialize)]")
        .type_attribute("praxis.v1.EnvRandomize", "#[derive(serde::Deserialize)] #[serde(default)]")
        .file_descriptor_set_path(out.join("praxis_descriptor.bin"))
        .compile_with_config(config, &["praxis/v1/control.proto", "praxis/v1/bench.proto"], &["."])?;
    // TensorBoard's event records: messages only, no service.
    let mut config = prost_build_config()?;
    config.compile_protos(&["tensorboard/event.proto"], &["."])?;
    println!("cargo:rerun-if-changed=praxis/v1");
    println!("cargo:rerun-if-changed=tensorboard");
    Ok(())
}
