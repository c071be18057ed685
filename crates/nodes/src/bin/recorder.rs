//! `recorder CONFIG --run-id ID --out DIR`: the recorder process of a loop.
fn main() -> std::process::ExitCode {
    npd_nodes::shell::process_main("recorder", |a| npd_nodes::recorder::run(a).map(|_| ()))
}
