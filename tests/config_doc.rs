//! docs/config.md is the reference of the config: its tables list exactly
//! the keys the parser accepts, each default it gives is the parser's, and
//! each key it calls required is refused when left out.
//!
//! The keys come from the typed config itself, not from a list kept here: a
//! `RawConfig` with every optional part present is serialised, once per
//! controller kind, and its leaves are the keys. Its parts are written as
//! struct literals, and the kinds are matched exhaustively, so that a new
//! field or kind does not compile here until it is in the test, and then
//! fails the test until it is in the document.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use npd_model::config::{
    FaultInjection, InjectedTorque, RawConfig, RawController, RawExternal, RawGravityModel, RawNpd,
    RawPd, RawRobot, RawRuntime,
};
use serde_json::Value;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn model() -> Option<RawGravityModel> {
    Some(RawGravityModel {
        masses_kg: vec![10.0, 3.0],
        lengths_m: vec![1.1, 0.8],
        gravity_mps2: 9.8,
    })
}

/// One controller of each kind, with every optional key given.
fn every_kind() -> Vec<RawController> {
    let kinds = vec![
        RawController::Npd(RawNpd {
            ap: vec![90.0, 20.0],
            bp: vec![560.0, 950.0],
            ad: vec![14.0, 0.6],
            epsilon: 0.001,
            gravity_model: model(),
        }),
        RawController::Pd(RawPd {
            kp: vec![460.0, 115.0],
            kd: vec![160.0, 28.0],
            gravity_model: model(),
        }),
        RawController::External(RawExternal {
            command: vec!["python3".into(), "c.py".into()],
            gravity_model: model(),
        }),
    ];
    // A new kind stops this match from compiling, so it cannot be missed.
    let covered: BTreeSet<usize> = kinds
        .iter()
        .map(|k| match k {
            RawController::Npd(_) => 0,
            RawController::Pd(_) => 1,
            RawController::External(_) => 2,
        })
        .collect();
    assert_eq!(covered.len(), 3);
    kinds
}

/// The paper's config with `controller`, every `[runtime]` key (its
/// defaults) and `[fault_injection]`, as the JSON value serde makes of it.
fn full_configs() -> Vec<Value> {
    let text = std::fs::read_to_string(root().join("configs/paper-npd.toml")).unwrap();
    let base = RawConfig::from_toml_str(&text, Path::new("paper-npd.toml")).unwrap();
    every_kind()
        .into_iter()
        .map(|controller| {
            // Every field named, so that a new one does not compile here.
            let c = RawConfig {
                // A key written only when set (`skip_serializing_if`), set.
                robot: RawRobot {
                    hold_off_chain: true,
                    ..base.robot.clone()
                },
                initial: base.initial.clone(),
                target: base.target.clone(),
                controller,
                loop_: base.loop_.clone(),
                runtime: RawRuntime::default(),
                fault_injection: Some(FaultInjection {
                    torque: InjectedTorque::Nan,
                    at_step: 0,
                    steps: 1,
                    delay_us: 3000,
                }),
            };
            serde_json::to_value(&c).unwrap()
        })
        .collect()
}

/// Dotted paths of the leaves (a value that is not a table) of `v`.
fn leaves(v: &Value, prefix: &str, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(child, &path, out);
            }
        }
        _ => {
            out.insert(prefix.to_owned());
        }
    }
}

fn parser_keys() -> BTreeSet<String> {
    let mut keys = BTreeSet::new();
    for c in full_configs() {
        leaves(&c, "", &mut keys);
    }
    keys
}

/// `section.key` → the default cell of its row, from every table under a
/// `## \`[section]\`` heading of docs/config.md.
fn documented(md: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut section: Option<String> = None;
    for line in md.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            section = h
                .strip_prefix("`[")
                .and_then(|h| h.split_once("]`"))
                .map(|(name, _)| name.to_owned());
        } else if let Some(section) = &section
            && line.starts_with("| `")
        {
            let cells: Vec<&str> = line.split(" | ").map(str::trim).collect();
            let key = cells[0].trim_start_matches("| ").trim_matches('`');
            let full = format!("{section}.{key}");
            let default = cells.get(2).copied().unwrap_or_default().to_owned();
            assert!(
                out.insert(full.clone(), default).is_none(),
                "{full} is documented twice"
            );
        }
    }
    out
}

fn config_md() -> String {
    std::fs::read_to_string(root().join("docs/config.md")).unwrap()
}

#[test]
fn config_md_lists_exactly_the_keys_the_parser_accepts() {
    let doc: BTreeSet<String> = documented(&config_md()).into_keys().collect();
    let parser = parser_keys();
    // The walk is real: it reaches into nested tables and every kind.
    for k in [
        "robot.masses_kg",
        "controller.gravity_model.gravity_mps2",
        "controller.command",
        "loop.integrator_substeps",
        "runtime.safe_damping",
        "fault_injection.at_step",
    ] {
        assert!(parser.contains(k), "{k} not among {parser:?}");
    }
    let undocumented: Vec<_> = parser.difference(&doc).collect();
    let unknown: Vec<_> = doc.difference(&parser).collect();
    assert!(
        undocumented.is_empty(),
        "keys the parser accepts that docs/config.md does not list: {undocumented:?}"
    );
    assert!(
        unknown.is_empty(),
        "keys docs/config.md lists that the parser refuses: {unknown:?}"
    );
}

/// `v` without the leaf at the dotted `path`; `None` if it has no such leaf.
fn without(v: &Value, path: &str) -> Option<Value> {
    let mut v = v.clone();
    let (parents, key) = path.rsplit_once('.').unwrap();
    let mut table = &mut v;
    for p in parents.split('.') {
        table = table.get_mut(p)?;
    }
    table.as_object_mut()?.remove(key)?;
    Some(v)
}

fn lookup<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.').fold(v, |v, k| &v[k])
}

#[test]
fn config_md_gives_the_parsers_defaults_and_required_keys() {
    let configs = full_configs();
    let mut checked = 0;
    for (key, default) in documented(&config_md()) {
        for full in &configs {
            let Some(cut) = without(full, &key) else {
                continue; // a key of another controller kind
            };
            let parsed = serde_json::from_value::<RawConfig>(cut);
            if default.starts_with("required") {
                // Refused by the parser, or (a key required only of the
                // paper's arm) by validation.
                let refused = match &parsed {
                    Err(_) => true,
                    Ok(raw) => raw.validate(std::path::Path::new("doc.toml")).is_err(),
                };
                assert!(
                    refused,
                    "docs/config.md says {key} is required, but a config without it loads"
                );
            } else if default == "none" {
                let parsed = parsed.unwrap_or_else(|e| {
                    panic!("docs/config.md says {key} may be left out, but without it: {e}")
                });
                let got = serde_json::to_value(&parsed).unwrap();
                assert!(
                    lookup(&got, &key).is_null(),
                    "{key} has a value when left out"
                );
            } else {
                let parsed = parsed.unwrap_or_else(|e| {
                    panic!("docs/config.md gives {key} a default, but without it: {e}")
                });
                let literal = default.trim_matches('`');
                let doc_value: toml::Value = toml::from_str::<toml::Table>(&format!("x = {literal}"))
                    .unwrap_or_else(|e| {
                        panic!("default of {key} in docs/config.md, {default:?}, is not one TOML value: {e}")
                    })
                    .remove("x")
                    .unwrap();
                let got = serde_json::to_value(&parsed).unwrap();
                // A flag is written only when set (`skip_serializing_if`):
                // absent, it is false.
                let got = match lookup(&got, &key) {
                    Value::Null if literal == "false" => &Value::Bool(false),
                    v => v,
                };
                assert_eq!(
                    &serde_json::to_value(doc_value).unwrap(),
                    got,
                    "default of {key}: docs/config.md says {default}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 40, "only {checked} keys checked");
}
