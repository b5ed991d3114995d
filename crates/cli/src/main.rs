fn main() -> std::process::ExitCode {
    coseg_cli::run()
}
