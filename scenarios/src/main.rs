//! The `ctwin` binary.

fn main() -> std::process::ExitCode {
    ctwin_scenarios::cli::main_entry()
}
