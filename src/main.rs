//! The `wavetrace` binary: a thin wrapper that maps the CLI's result to an exit code.

fn main() -> std::process::ExitCode {
    wavetrace::cli::main()
}
