//! The config loader against the paper's files and bad input.

use super::*;

const PAPER_NPD: &str = include_str!("../../../../configs/paper-npd.toml");

fn load(text: &str) -> Result<Config, ConfigError> {
    Config::from_toml_str(text, Path::new("test.toml"))
}

#[test]
fn paper_config_loads_with_table_1_gains() {
    let c = load(PAPER_NPD).unwrap();
    assert_eq!(
        c.controller.law,
        ControlLawConfig::Npd {
            ap: [90.0, 20.0].into(),
            bp: [560.0, 950.0].into(),
            ad: [14.0, 0.6].into(),
            epsilon: 0.001
        }
    );
    assert_eq!(c.loop_.steps(), 2000);
    assert_eq!(c.controller.gravity_model, c.robot.arm);
}

#[test]
fn negative_mass_names_field_and_value() {
    let text = PAPER_NPD.replace("masses_kg = [10.0, 3.0]", "masses_kg = [10.0, -3.0]");
    let e = load(&text).unwrap_err().to_string();
    assert!(e.contains("robot.masses_kg[1]"), "{e}");
    assert!(e.contains("-3"), "{e}");
}

#[test]
fn unknown_field_is_rejected() {
    let text = PAPER_NPD.replace("[target]", "[target]\nspeed = 3");
    let e = load(&text).unwrap_err().to_string();
    assert!(e.contains("unknown field `speed`"), "{e}");
    assert!(!e.contains('\n'), "one line: {e}");
}

#[test]
fn wrong_length_is_rejected() {
    let text = PAPER_NPD.replace("q_rad = [1.0, 1.5]", "q_rad = [1.0, 1.5, 2.0]");
    let e = load(&text).unwrap_err().to_string();
    assert!(e.contains("target.q_rad") && e.contains("got 3"), "{e}");
}

#[test]
fn nan_rate_and_zero_rate_are_rejected() {
    for bad in [
        "rate_hz = nan",
        "rate_hz = 0.0",
        "rate_hz = -5.0",
        "rate_hz = inf",
    ] {
        let text = PAPER_NPD.replace("rate_hz = 1000.0", bad);
        let e = load(&text).unwrap_err().to_string();
        assert!(e.contains("loop.rate_hz"), "{bad}: {e}");
    }
}

#[test]
fn unknown_controller_kind_is_rejected() {
    let text = PAPER_NPD.replace("kind = \"npd\"", "kind = \"pid\"");
    let e = load(&text).unwrap_err().to_string();
    assert!(e.contains("pid"), "{e}");
}

#[test]
fn custom_gravity_model_is_used() {
    let text = PAPER_NPD.replace(
        "epsilon = 0.001",
        "epsilon = 0.001\ngravity_model = { masses_kg = [11.0, 3.0], lengths_m = [1.1, 0.8], gravity_mps2 = 9.81 }",
    );
    let c = load(&text).unwrap();
    assert_eq!(
        c.controller.gravity_model.paper().unwrap().masses_kg,
        [11.0, 3.0]
    );
    assert_eq!(c.robot.arm.paper().unwrap().masses_kg, [10.0, 3.0]);
}

#[test]
fn wake_overridden_keeps_the_spin_budget_only_when_it_spins_already() {
    let spinning = WakeMechanism::SpinThenBlock { spin_us: 7 };
    let st = RawWake::SpinThenBlock;
    assert_eq!(spinning.overridden_by(st), spinning);
    assert_eq!(
        WakeMechanism::Event.overridden_by(st),
        WakeMechanism::SpinThenBlock { spin_us: 50 }
    );
    assert_eq!(spinning.overridden_by(RawWake::Spin), WakeMechanism::Spin);
    assert_eq!(spinning.overridden_by(RawWake::Event), WakeMechanism::Event);
}
