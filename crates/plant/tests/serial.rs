//! The n-joint plant against the paper's closed-form plant, and its
//! physics on a 7-joint arm.

use std::path::Path;

use npd_control::{BuiltinLaw, Controller, GravityModel, PdGains};
use npd_model::{Config, JointVec};
use npd_plant::{ArmPlant, SerialModel, SerialPlant};
use npd_robot::{Chain, ChainSpec, Workspace, urdf};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// The largest |a_j − b_j|.
fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn the_paper_run_through_aba_stays_within_1e_12_rad_of_the_closed_form() {
    for name in ["paper-npd.toml", "paper-pd.toml"] {
        let cfg = Config::load(&root().join("configs").join(name)).unwrap();
        let mut ctl = Controller::from_config(&cfg).unwrap();
        let mut closed = ArmPlant::paper(&cfg);
        let a = cfg.robot.arm.paper().unwrap();
        let chain = Chain::planar_two_link(a.masses_kg, a.lengths_m, a.gravity_mps2);
        let mut serial = ArmPlant::serial(&cfg, chain);
        let l = &cfg.loop_;
        let (mut worst_q, mut worst_tau, mut saturated_steps) = (0.0_f64, 0.0_f64, 0);
        let steps = (l.duration_s * l.rate_hz).round() as usize;
        for _ in 0..steps {
            // Each plant is driven by the controller seeing its own state.
            let tau_closed = ctl.compute(&closed.q(), &closed.dq()).tau_cmd;
            let tau_serial = ctl.compute(&serial.q(), &serial.dq()).tau_cmd;
            let out = closed.step(&tau_closed);
            let bits = serial.step(&tau_serial).saturated;
            assert_eq!(bits, out.saturated);
            saturated_steps += usize::from(bits != 0);
            worst_q = worst_q.max(max_diff(&closed.q(), &serial.q()));
            worst_tau = worst_tau.max(max_diff(&tau_closed, &tau_serial));
        }
        eprintln!(
            "{name}: {steps} steps, max |Δq| {worst_q:.2e} rad, max |Δτ| {worst_tau:.2e} N m, {saturated_steps} saturated"
        );
        assert!(worst_q <= 1e-12, "{name}: q differs by {worst_q:e} rad");
        // The run moved each joint most of the way to its target (the
        // comparison is not of two arms at rest; friction and the
        // disturbance leave the paper's steady-state offsets).
        let q = closed.q();
        for j in 0..2 {
            let moved = (q[j] - cfg.initial_q[j]) / (cfg.target_q[j] - cfg.initial_q[j]);
            assert!(moved > 0.8, "{name}: {q:?}");
        }
    }
}

/// U(q) = −Σ m gᵀ c(q), from the bodies' centres of mass placed by forward
/// kinematics (not by the dynamics under test).
fn potential(chain: &Chain, q: &[f64]) -> f64 {
    let poses = chain.link_poses(q);
    chain
        .joints
        .iter()
        .zip(&poses)
        .map(|(j, p)| -j.body.mass * chain.gravity.dot(&(p.rot * j.body.com + p.pos)))
        .sum()
}

/// The Panda of configs/robots/, its fingers held closed.
fn panda() -> Chain {
    let spec = ChainSpec {
        fixed_joints: vec![
            ("panda_finger_joint1".into(), 0.0),
            ("panda_finger_joint2".into(), 0.0),
        ],
        ..ChainSpec::default()
    };
    urdf::read_file(&root().join("configs/robots/panda.urdf"), &spec).unwrap()
}

#[test]
fn a_frictionless_panda_falling_freely_keeps_its_energy() {
    let chain = panda();
    let mut model = SerialModel::of_chain(chain.clone());
    model.viscous.fill(0.0);
    let q0 = [0.3, -0.5, 0.2, -1.8, 0.4, 1.2, -0.3];
    let mut plant = SerialPlant::new(model, &q0, &[0.0; 7], 0.001, 10);
    let mut w = Workspace::new(&chain);
    let mut energy = |p: &SerialPlant| {
        let m = chain.mass_matrix(&mut w, p.q()).clone();
        let v = nalgebra::DVector::from_column_slice(p.dq());
        0.5 * v.dot(&(m * &v)) + potential(&chain, p.q())
    };
    let e0 = energy(&plant);
    let mut worst = 0.0_f64;
    for _ in 0..1000 {
        plant.step(&[0.0; 7]);
        worst = worst.max((energy(&plant) - e0).abs());
    }
    let fallen = potential(&chain, &q0) - potential(&chain, plant.q());
    eprintln!(
        "Panda, 1 s of free fall: {fallen:.3} J of potential energy turned kinetic, energy drift {worst:.2e} J"
    );
    assert!(fallen > 1.0, "the arm fell: {fallen} J");
    assert!(
        worst < 1e-6 * fallen,
        "energy drift {worst:e} J of {fallen} J"
    );
}

#[test]
fn saturation_clamps_each_joint_to_its_urdf_effort() {
    let chain = urdf::read_file(
        &root().join("configs/robots/ur5.urdf"),
        &ChainSpec::default(),
    )
    .unwrap();
    let model = SerialModel::of_chain(chain);
    assert_eq!(model.torque_limits, [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]);
    let mut tau = [0.0; 6];
    let bits = model.saturate(&[200.0, -10.0, -151.0, 28.0, 30.0, 0.0], &mut tau);
    assert_eq!(tau, [150.0, -10.0, -150.0, 28.0, 28.0, 0.0]);
    assert_eq!(bits, 0b10101);
}

/// PD with exact gravity compensation brings any arm to rest at its set
/// point (Takegaki and Arimoto, the result the paper's section 3 builds
/// on): the Panda, from a home pose to a step of 0.3 rad on every joint,
/// with torques inside its URDF limits all the way.
#[test]
fn the_panda_under_pd_with_gravity_compensation_settles_at_its_target() {
    let chain = panda();
    let home = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8];
    let target: Vec<f64> = home.iter().map(|q| q + 0.3).collect();
    let law = BuiltinLaw::Pd(PdGains {
        kp: JointVec::new([150.0, 150.0, 150.0, 150.0, 30.0, 30.0, 15.0]),
        kd: JointVec::new([25.0, 25.0, 20.0, 20.0, 3.0, 3.0, 1.5]),
    });
    let target_v = JointVec::try_from_slice(&target).unwrap();
    let mut ctl = Controller::new(law, target_v, GravityModel::of_chain(chain.clone()));
    let mut plant = SerialPlant::new(SerialModel::of_chain(chain), &home, &[0.0; 7], 0.001, 10);
    let mut saturated = 0;
    for _ in 0..3000 {
        let tau = ctl.compute(plant.q(), plant.dq()).tau_cmd;
        saturated += usize::from(plant.step(&tau) != 0);
    }
    let err = plant
        .q()
        .iter()
        .zip(&target)
        .map(|(q, t)| (q - t).abs())
        .fold(0.0, f64::max);
    let speed = plant.dq().iter().map(|v| v.abs()).fold(0.0, f64::max);
    eprintln!(
        "Panda after 3 s: max |e| {err:.2e} rad, max |q̇| {speed:.2e} rad/s, {saturated} saturated steps"
    );
    assert!(err < 1e-3 && speed < 1e-3, "max |e| {err}, max |q̇| {speed}");
    assert_eq!(saturated, 0);
}
