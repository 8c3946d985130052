//! The praxis CLI, built inside the test package so its tests can launch it.

fn main() -> std::process::ExitCode {
    praxis::main()
}
