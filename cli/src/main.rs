//! The `ctwin` binary.

fn main() -> std::process::ExitCode {
    ctwin_cli::main_entry()
}
