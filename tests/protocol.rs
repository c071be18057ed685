//! docs/protocol.md is a contract: its payload tables give the real
//! `#[repr(C)]` offsets and sizes, its type and service names are the ones
//! the processes use, and a controller that has only the four ports the page
//! asks for (state subscriber, torque publisher, `state_ready` listener,
//! `torque_ready` notifier) runs a whole loop with the real plant and
//! recorder. The controller side does not link the simulator.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use common::wire::{Layout, real_layouts};
use iceoryx2::prelude::*;
use npd_protocol::RunId;
use npd_protocol::services::{self, ServiceNames};
use npd_protocol::wire::{JointState, PROTOCOL_VERSION, STATE_LAST, Torque};

fn protocol_md() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/protocol.md")).unwrap()
}

/// Every `### \`TYPE\` (N bytes)` section and the (field, offset, size) rows
/// of its table, as the document states them.
fn documented_layouts(md: &str) -> BTreeMap<String, (usize, Layout)> {
    let mut out = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in md.lines() {
        if let Some(h) = line.strip_prefix("### `") {
            let (name, rest) = h.split_once('`').unwrap();
            let bytes: usize = rest
                .trim()
                .trim_start_matches('(')
                .split_whitespace()
                .next()
                .unwrap()
                .parse()
                .unwrap_or_else(|_| panic!("no size in heading {line:?}"));
            out.insert(name.to_owned(), (bytes, Vec::new()));
            current = Some(name.to_owned());
        } else if line.starts_with("## ") {
            current = None;
        } else if let Some(name) = &current
            && line.starts_with('|')
        {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let (Ok(offset), Ok(size)) = (cells[1].parse::<usize>(), cells[2].parse::<usize>())
            else {
                continue; // header and separator rows
            };
            let field: &'static str = cells[3].trim_matches('`').to_owned().leak();
            out.get_mut(name).unwrap().1.push((field, offset, size));
        }
    }
    out
}

#[test]
fn documented_payload_layouts_are_the_real_ones() {
    let doc = documented_layouts(&protocol_md());
    let real = real_layouts();
    let doc_names: Vec<&str> = doc.keys().map(String::as_str).collect();
    let real_names: Vec<&str> = real.keys().copied().collect();
    assert_eq!(doc_names, real_names, "payload type names");
    for (name, (size, fields)) in &real {
        let (doc_size, doc_fields) = &doc[*name];
        assert_eq!(doc_size, size, "size of {name}");
        assert_eq!(doc_fields, fields, "fields of {name} (field, offset, size)");
        // Sizes add up to the whole: no field left out, no hidden padding.
        assert_eq!(fields.iter().map(|f| f.2).sum::<usize>(), *size, "{name}");
    }
}

#[test]
fn documented_names_and_version_are_the_real_ones() {
    let md = protocol_md();
    assert!(
        md.contains(&format!("protocol version **{PROTOCOL_VERSION}**")),
        "docs/protocol.md states another protocol version than {PROTOCOL_VERSION}"
    );
    let run = RunId::new("RUN").unwrap();
    let n = ServiceNames::of(&run).unwrap();
    for s in [
        &n.state,
        &n.torque,
        &n.step,
        &n.events,
        &n.state_ready,
        &n.torque_ready,
    ] {
        let documented = format!("`{}`", s.as_str().replace("RUN", "<run>"));
        assert!(
            md.contains(&documented),
            "{documented} not in docs/protocol.md"
        );
    }
    assert!(md.contains(&format!(
        "`{}`",
        services::shm_prefix(&run).replace("RUN", "<run>")
    )));
    assert!(md.contains(&format!("`{}`", services::RUNS_ROOT)));
    // The value `npd run` gives a controller in its environment, in both
    // tables that list it.
    let own = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/own-controller.md"),
    )
    .unwrap();
    let row = format!(
        "| `{}` | `{PROTOCOL_VERSION}` |",
        npd_protocol::names::env::PROTOCOL_VERSION
    );
    for (doc, text) in [("protocol.md", &md), ("own-controller.md", &own)] {
        assert!(text.contains(&row), "docs/{doc} lacks {row:?}");
    }
    assert!(md.contains(&format!(
        "| subscriber max buffer size | {} |",
        services::RECORDER_QUEUE
    )));
}

#[test]
fn the_controller_side_does_not_link_the_simulator() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let tree = |package: &str| {
        let o = std::process::Command::new(&cargo)
            .args([
                "tree",
                "--offline",
                "-e",
                "normal",
                "--prefix",
                "none",
                "-p",
                package,
            ])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let control = tree("npd-control");
    // The walk is real: it finds the crates the laws do use.
    assert!(control.contains("npd-model v") && control.contains("nalgebra v"));
    for other in ["npd-plant v", "iceoryx2 v", "npd-nodes v"] {
        assert!(
            !control.contains(other),
            "npd-control links {other}:\n{control}"
        );
    }
    assert!(tree("npd-plant").contains("npd-model v"));
    // The controller's process shell shares a crate with the plant's, but
    // never reaches into the simulator.
    let shell = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/nodes/src/controller.rs"),
    )
    .unwrap();
    assert!(
        shell.contains("npd_control::"),
        "the check reads the right file"
    );
    assert!(!shell.contains("npd_plant") && !shell.contains("crate::plant"));
}

/// Opens a service that the plant or recorder creates, retrying until it exists.
fn open_topic<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()> {
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        match node.service_builder(name).publish_subscribe::<T>().open() {
            Ok(s) => return s,
            Err(e) if Instant::now() > end => panic!("opening {name}: {e:?}"),
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

fn open_event(
    node: &Node<ipc::Service>,
    name: &ServiceName,
) -> iceoryx2::service::port_factory::event::PortFactory<ipc::Service> {
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        match node.service_builder(name).event().open() {
            Ok(s) => return s,
            Err(e) if Instant::now() > end => panic!("opening {name}: {e:?}"),
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

fn spawn_role(role: &str, config: &Path, run: &str, out: &Path) -> std::process::Child {
    common::npd()
        .args([role, config.to_str().unwrap(), "--run-id", run, "--out"])
        .arg(out)
        .args(["--mode", "lockstep", "--duration", "0.3"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn a_controller_with_only_the_four_documented_ports_runs_the_loop() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("proto4p{}", std::process::id());
    let run = RunId::new(&run_id).unwrap();
    let cfg = common::config("paper-pd.toml");
    let mut recorder = spawn_role("recorder", &cfg, &run_id, dir.path());
    let mut plant = spawn_role("plant", &cfg, &run_id, dir.path());

    // The controller of the page: four ports, no /events, zero torque.
    let answered = {
        let node = services::create_node(&run, "four-port-controller").unwrap();
        let n = ServiceNames::of(&run).unwrap();
        let states = open_topic::<JointState>(&node, &n.state)
            .subscriber_builder()
            .buffer_size(8)
            .create()
            .unwrap();
        let torques = open_topic::<Torque>(&node, &n.torque)
            .publisher_builder()
            .create()
            .unwrap();
        let state_ready = open_event(&node, &n.state_ready)
            .listener_builder()
            .create()
            .unwrap();
        let torque_ready = open_event(&node, &n.torque_ready)
            .notifier_builder()
            .create()
            .unwrap();
        let mut answered = 0u64;
        let end = Instant::now() + Duration::from_secs(30);
        'run: while Instant::now() < end {
            let _ = state_ready.timed_wait(|_| {}, Duration::from_millis(20));
            while let Some(s) = states.receive().unwrap() {
                torques
                    .send_copy(Torque {
                        seq: s.seq,
                        ..Torque::default()
                    })
                    .unwrap();
                torque_ready.notify().unwrap();
                answered += 1;
                if s.flags & STATE_LAST != 0 {
                    break 'run;
                }
            }
        }
        answered
    };
    let p = plant.wait().unwrap();
    let r = recorder.wait().unwrap();
    services::leave_run(&run);
    let mut err = String::new();
    use std::io::Read;
    plant
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(p.success(), "plant: {p:?}: {err}");
    assert!(r.success(), "recorder: {r:?}");
    assert_eq!(answered, 300, "every state answered");
    let (log, traj, _) = common::recorded(dir.path());
    assert_eq!(traj.steps.len(), 300);
    assert_eq!(
        log.metadata["protocol_version"],
        PROTOCOL_VERSION.to_string()
    );
    common::assert_run_left_nothing(&run_id);
}

#[test]
fn the_plant_says_truly_which_peers_are_missing() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("protomiss{}", std::process::id());
    let run = RunId::new(&run_id).unwrap();
    // The plant's peer count is taken at this deadline: the test's two
    // ports must be there by then, even after a slow start of this thread.
    let cfg = common::config_with_runtime(dir.path(), "paper-pd.toml", "startup_timeout_ms = 4000");
    let mut plant = spawn_role("plant", &cfg, &run_id, dir.path());
    let status = {
        // A controller's two ports, no recorder.
        let node = services::create_node(&run, "half-a-loop").unwrap();
        let n = ServiceNames::of(&run).unwrap();
        let _states = open_topic::<JointState>(&node, &n.state)
            .subscriber_builder()
            .create()
            .unwrap();
        let _torques = open_topic::<Torque>(&node, &n.torque)
            .publisher_builder()
            .create()
            .unwrap();
        plant.wait().unwrap()
    };
    services::leave_run(&run);
    let mut err = String::new();
    use std::io::Read;
    plant
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    for said in [
        "1 torque publisher(s) (the controller's; 1 needed)",
        "1 state subscriber(s) (2 needed: the controller and the recorder)",
        "0 step-report subscriber(s) (the recorder's; 1 needed)",
    ] {
        assert!(err.contains(said), "{said:?} not in {err:?}");
    }
    assert_eq!(err.lines().count(), 1, "one line: {err:?}");
    common::assert_run_left_nothing(&run_id);
}

#[test]
fn documented_flags_event_kinds_and_codes_are_the_real_ones() {
    use npd_protocol::wire::*;
    let md = protocol_md();
    let has = |s: String| assert!(md.contains(&s), "{s:?} not in docs/protocol.md");
    has(format!("bit 0 `STATE_LAST` (value {STATE_LAST})"));
    assert_eq!(STATE_LAST, 1 << 0);
    has(format!("bit 1 `STATE_WARMUP` (value {STATE_WARMUP})"));
    assert_eq!(STATE_WARMUP, 1 << 1);
    has(format!(
        "`WARMUP_SEQ_BASE` = 2^{} = {WARMUP_SEQ_BASE}",
        WARMUP_SEQ_BASE.trailing_zeros()
    ));
    for (name, value) in [
        ("STEP_DEADLINE_MISS", STEP_DEADLINE_MISS),
        ("STEP_LAST", STEP_LAST),
        ("STEP_TORQUE_REJECTED", STEP_TORQUE_REJECTED),
        ("STEP_SAFE_ACTION", STEP_SAFE_ACTION),
    ] {
        has(format!(
            "| `{name}` | bit {} ({value}) |",
            value.trailing_zeros()
        ));
    }
    for (j, joint) in ["joint 1", "joint 2"].iter().enumerate() {
        let bit = STEP_SATURATED_SHIFT + j as u32;
        has(format!(
            "| saturated, {joint} | bit {bit} ({}) |",
            1u32 << bit
        ));
    }
    let mut code = 1;
    while let Some(kind) = EventKind::from_code(code) {
        has(format!("| `{}` | {code} |", kind.name()));
        code += 1;
    }
    assert_eq!(code, 12, "event kinds 1-11");
    has(format!(
        "reason: {REJECT_NOT_FINITE} not finite, {REJECT_ABSURD} beyond `absurd_torque_multiple` × limit, {REJECT_FUTURE_SEQ} the seq of a state not yet published"
    ));
    has(format!(
        "`source` is {SOURCE_PLANT} plant, {SOURCE_CONTROLLER} controller, {SOURCE_RECORDER} recorder"
    ));
    let sizes = [
        std::mem::size_of::<JointState>(),
        std::mem::size_of::<Torque>(),
        std::mem::size_of::<StepReport>(),
        std::mem::size_of::<Event>(),
    ];
    has(format!(
        "the size ({}, {}, {}, {} bytes) and the alignment ({})",
        sizes[0],
        sizes[1],
        sizes[2],
        sizes[3],
        std::mem::align_of::<JointState>()
    ));
    for a in [
        std::mem::align_of::<Torque>(),
        std::mem::align_of::<StepReport>(),
        std::mem::align_of::<Event>(),
    ] {
        assert_eq!(a, std::mem::align_of::<JointState>());
    }
}

/// Processes of one run started by hand with configs of different arms:
/// the controller and the recorder refuse the plant's states in one line
/// naming both joint counts, exit 2 (they panicked), and the plant ends.
#[test]
fn processes_started_with_configs_of_different_arms_refuse_each_other() {
    for (controller, recorder, who) in [
        ("panda-npd.toml", "paper-npd.toml", "controller"),
        ("paper-npd.toml", "panda-npd.toml", "recorder"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let run_id = format!("protoarm{who}{}", std::process::id());
        let run = RunId::new(&run_id).unwrap();
        let mut r = spawn_role("recorder", &common::config(recorder), &run_id, dir.path());
        let mut c = spawn_role(
            "controller",
            &common::config(controller),
            &run_id,
            dir.path(),
        );
        let mut p = spawn_role(
            "plant",
            &common::config("paper-npd.toml"),
            &run_id,
            dir.path(),
        );
        let (c_status, r_status) = (c.wait().unwrap(), r.wait().unwrap());
        let _ = p.wait();
        services::leave_run(&run);
        let (status, child) = if who == "controller" {
            (c_status, &mut c)
        } else {
            (r_status, &mut r)
        };
        let mut err = String::new();
        use std::io::Read;
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        assert_eq!(status.code(), Some(2), "{who}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{who}: {err}");
        assert!(
            err.contains("the plant publishes states of 2 joints; this config's arm has 7"),
            "{who}: {err}"
        );
    }
}
