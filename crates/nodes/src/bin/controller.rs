//! `controller CONFIG --run-id ID --out DIR`: the controller process of a loop.
fn main() -> std::process::ExitCode {
    npd_nodes::shell::process_main("controller", |a| npd_nodes::controller::run(a).map(|_| ()))
}
