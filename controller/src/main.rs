//! `controller CONFIG --run-id ID --out DIR`: the controller process of a loop.
fn main() -> std::process::ExitCode {
    npd_ipc::process_main("controller", |a| {
        npd_controller::process::run(a).map(|_| ())
    })
}
