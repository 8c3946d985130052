//! The `praxis` command; everything it does lives in the library.

fn main() -> std::process::ExitCode {
    praxis::main()
}
