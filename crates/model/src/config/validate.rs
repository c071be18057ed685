//! Validation of a [`RawConfig`] into a [`Config`]: positive containment
//! checks, so NaN fails, and one line naming the field and the value.

use std::path::Path;

use super::*;

/// The most RK4 substeps a period may take: 1000 already make the paper
/// arm's period 160 µs and the Panda's 7 ms.
pub const MAX_SUBSTEPS: u32 = 1000;

impl RawConfig {
    /// Parses TOML text without validating values.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<RawConfig, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_owned(),
            message: one_line_toml_error(&e, text),
        })
    }

    /// Checks every value and produces the typed [`Config`].
    ///
    /// A config file's poses must also lie within the URDF's joint limits
    /// (a log's recorded config, read by [`RawConfig::validate_on`] alone,
    /// is not held to a rule newer than the log).
    pub fn validate(&self, path: &Path) -> Result<Config, ConfigError> {
        let chain = self.chain(path)?;
        if let Some(c) = &chain {
            let v = Validator { path, dof: c.dof() };
            let limits = position_limits(c);
            v.within_limits("initial.q_rad", &self.initial.q_rad, &limits)?;
            v.within_limits("target.q_rad", &self.target.q_rad, &limits)?;
        }
        self.validate_on(path, chain)
    }

    /// [`RawConfig::validate`] for the arm `chain` (the one `[robot] urdf`
    /// gives, however it was read; `None` for the paper's arm).
    pub(super) fn validate_on(
        &self,
        path: &Path,
        chain: Option<npd_robot::Chain>,
    ) -> Result<Config, ConfigError> {
        let (robot, dof) = self.robot(path, chain)?;
        let v = Validator { path, dof };
        let initial_q = v.array("initial.q_rad", &self.initial.q_rad, Check::Finite)?;
        let initial_dq = v.array("initial.dq_radps", &self.initial.dq_radps, Check::Finite)?;
        let target_q = v.array("target.q_rad", &self.target.q_rad, Check::Finite)?;
        let controller = self.controller(&v, robot.arm)?;
        let loop_ = self.loop_config(&v)?;
        let runtime = self.runtime(&v, &robot)?;
        Ok(Config {
            fault_injection: match self.fault_injection {
                Some(f) if f.delay_us > 1_000_000 => {
                    return Err(v.invalid(
                        "fault_injection.delay_us",
                        format!("must be at most 1000000 µs, got {}", f.delay_us),
                    ));
                }
                f => f,
            },
            runtime,
            robot,
            initial_q,
            initial_dq,
            target_q,
            controller,
            loop_,
        })
    }

    /// `[robot]` and its number of joints: the paper's arm, or a URDF's.
    fn robot(
        &self,
        path: &Path,
        chain: Option<npd_robot::Chain>,
    ) -> Result<(Robot, usize), ConfigError> {
        match chain {
            None => Ok((self.paper_robot(&Validator { path, dof: JOINTS })?, JOINTS)),
            Some(chain) => {
                let v = Validator {
                    path,
                    dof: chain.dof(),
                };
                Ok((self.urdf_robot(&v, &chain)?, chain.dof()))
            }
        }
    }

    /// The chain of `[robot] urdf` (relative to the config's folder), or
    /// `None` without one.
    pub(super) fn chain(&self, path: &Path) -> Result<Option<npd_robot::Chain>, ConfigError> {
        self.chain_of(path, None)
    }

    /// The chain of `[robot] urdf`, read from `text` when given (a log's
    /// copy of the file) instead of the file the config names.
    pub(super) fn chain_of(
        &self,
        path: &Path,
        text: Option<&str>,
    ) -> Result<Option<npd_robot::Chain>, ConfigError> {
        let Some((urdf, spec)) = self.urdf(path)? else {
            return Ok(None);
        };
        let v = Validator { path, dof: 0 };
        let chain = match text {
            None => npd_robot::urdf::read_file(&urdf, &spec).map_err(|e| e.to_string()),
            Some(t) => npd_robot::urdf::chain_from_str(t, &spec).map_err(|e| {
                format!(
                    "{} (the copy of {} in the log): {e}",
                    path.display(),
                    urdf.display()
                )
            }),
        }
        .map_err(|e| v.invalid("robot.urdf", e))?;
        if chain.dof() > MAX_JOINTS {
            return Err(v.invalid(
                "robot.urdf",
                format!(
                    "{} moving joints, more than the {MAX_JOINTS} npd-rt takes",
                    chain.dof()
                ),
            ));
        }
        Ok(Some(chain))
    }

    /// The file `[robot] urdf` names (from the config's folder) and how
    /// to read its chain, or `None` without one.
    pub(super) fn urdf(
        &self,
        path: &Path,
    ) -> Result<Option<(std::path::PathBuf, npd_robot::ChainSpec)>, ConfigError> {
        let r = &self.robot;
        let v = Validator { path, dof: 0 };
        let Some(file) = &r.urdf else {
            for (field, given) in [
                ("robot.base_link", r.base_link.is_some()),
                ("robot.tip_link", r.tip_link.is_some()),
                ("robot.fixed_joints", !r.fixed_joints.is_empty()),
                ("robot.hold_off_chain", r.hold_off_chain),
                ("robot.mass_scale", r.mass_scale.is_some()),
            ] {
                if given {
                    return Err(v.invalid(field, "only with robot.urdf"));
                }
            }
            return Ok(None);
        };
        for (field, given) in [
            ("robot.masses_kg", r.masses_kg.is_some()),
            ("robot.lengths_m", r.lengths_m.is_some()),
        ] {
            if given {
                return Err(v.invalid(field, "not with robot.urdf (the URDF gives the bodies)"));
            }
        }
        if r.hold_off_chain && r.tip_link.is_none() {
            let why = "needs robot.tip_link, the end of the chain whose other joints it holds";
            return Err(v.invalid("robot.hold_off_chain", why));
        }
        let gravity = v.scalar(
            "robot.gravity_mps2",
            r.gravity_mps2.unwrap_or(9.81),
            Check::NonNegative,
        )?;
        let spec = npd_robot::ChainSpec {
            base_link: r.base_link.clone(),
            tip_link: r.tip_link.clone(),
            fixed_joints: r
                .fixed_joints
                .iter()
                .map(|(k, q)| (k.clone(), *q))
                .collect(),
            hold_off_chain: r.hold_off_chain,
            gravity_mps2: gravity,
        };
        let urdf = path.parent().unwrap_or(Path::new(".")).join(file);
        Ok(Some((urdf, spec)))
    }

    /// `[robot]` of the paper's arm: every field given.
    fn paper_robot(&self, v: &Validator) -> Result<Robot, ConfigError> {
        let r = &self.robot;
        let need = |field: &str, x: &Option<Vec<f64>>| -> Result<Vec<f64>, ConfigError> {
            x.clone()
                .ok_or_else(|| v.invalid(field, "missing (or give robot.urdf for an arm of yours)"))
        };
        let gravity = r
            .gravity_mps2
            .ok_or_else(|| v.invalid("robot.gravity_mps2", "missing"))?;
        let arm = ArmParams {
            masses_kg: v.pair(
                "robot.masses_kg",
                &need("robot.masses_kg", &r.masses_kg)?,
                Check::Positive,
            )?,
            lengths_m: v.pair(
                "robot.lengths_m",
                &need("robot.lengths_m", &r.lengths_m)?,
                Check::Positive,
            )?,
            gravity_mps2: v.scalar("robot.gravity_mps2", gravity, Check::NonNegative)?,
        };
        let per_joint =
            |field: &str, x: &Option<Vec<f64>>, c: Check| v.array(field, &need(field, x)?, c);
        Ok(Robot {
            arm: ArmModel::Paper(arm),
            torque_limits_nm: per_joint(
                "robot.torque_limits_nm",
                &r.torque_limits_nm,
                Check::Positive,
            )?,
            viscous_friction: per_joint(
                "robot.viscous_friction",
                &r.viscous_friction,
                Check::NonNegative,
            )?,
            coulomb_friction_nm: per_joint(
                "robot.coulomb_friction_nm",
                &r.coulomb_friction_nm,
                Check::NonNegative,
            )?,
            disturbance_amplitude_nm: per_joint(
                "robot.disturbance_amplitude_nm",
                &r.disturbance_amplitude_nm,
                Check::Finite,
            )?,
            mass_scale: JointVec::splat(JOINTS, 1.0),
        })
    }

    /// `[robot]` of a URDF arm: limits and friction from the file unless
    /// the config overrides them, no disturbance unless asked.
    fn urdf_robot(&self, v: &Validator, chain: &npd_robot::Chain) -> Result<Robot, ConfigError> {
        let r = &self.robot;
        let of_urdf = |f: fn(&npd_robot::JointLimits) -> f64| {
            JointVec::try_from_slice(
                &chain
                    .joints
                    .iter()
                    .map(|j| f(&j.limits))
                    .collect::<Vec<_>>(),
            )
            .expect("dof ≤ MAX_JOINTS")
        };
        let per_joint = |field: &str, x: &Option<Vec<f64>>, c: Check, default: JointVec| match x {
            Some(x) => v.array(field, x, c),
            None => Ok(default),
        };
        let limits = per_joint(
            "robot.torque_limits_nm",
            &r.torque_limits_nm,
            Check::Positive,
            of_urdf(|l| l.effort),
        )?;
        if let Some(j) = limits.iter().position(|l| !(l.is_finite() && *l > 0.0)) {
            return Err(v.invalid(
                &format!("robot.torque_limits_nm[{j}]"),
                format!(
                    "joint {} of the URDF has no positive <limit effort>: give the limits here",
                    chain.joints[j].name
                ),
            ));
        }
        Ok(Robot {
            arm: ArmModel::Urdf {
                dof: chain.dof(),
                gravity_mps2: r.gravity_mps2.unwrap_or(9.81),
            },
            torque_limits_nm: limits,
            viscous_friction: per_joint(
                "robot.viscous_friction",
                &r.viscous_friction,
                Check::NonNegative,
                of_urdf(|l| l.damping),
            )?,
            coulomb_friction_nm: per_joint(
                "robot.coulomb_friction_nm",
                &r.coulomb_friction_nm,
                Check::NonNegative,
                of_urdf(|l| l.friction),
            )?,
            disturbance_amplitude_nm: per_joint(
                "robot.disturbance_amplitude_nm",
                &r.disturbance_amplitude_nm,
                Check::Finite,
                JointVec::zeros(chain.dof()),
            )?,
            mass_scale: per_joint(
                "robot.mass_scale",
                &r.mass_scale,
                Check::Positive,
                JointVec::splat(chain.dof(), 1.0),
            )?,
        })
    }

    /// `[controller]`: the law's gains and the controller's model of G(q)
    /// (the plant's arm when not given).
    fn controller(&self, v: &Validator, arm: ArmModel) -> Result<ControllerConfig, ConfigError> {
        let path = v.path;
        let (law, model) = match &self.controller {
            RawController::Npd(RawNpd {
                ap,
                bp,
                ad,
                epsilon,
                gravity_model,
            }) => (
                ControlLawConfig::Npd {
                    ap: v.array("controller.ap", ap, Check::NonNegative)?,
                    bp: v.array("controller.bp", bp, Check::NonNegative)?,
                    ad: v.array("controller.ad", ad, Check::NonNegative)?,
                    epsilon: v.scalar("controller.epsilon", *epsilon, Check::Positive)?,
                },
                gravity_model,
            ),
            RawController::Pd(RawPd {
                kp,
                kd,
                gravity_model,
            }) => (
                ControlLawConfig::Pd {
                    kp: v.array("controller.kp", kp, Check::NonNegative)?,
                    kd: v.array("controller.kd", kd, Check::NonNegative)?,
                },
                gravity_model,
            ),
            RawController::External(RawExternal {
                command,
                gravity_model,
            }) => {
                if command.first().is_none_or(|p| p.trim().is_empty()) {
                    return Err(ConfigError::Invalid {
                        path: path.to_owned(),
                        field: "controller.command".into(),
                        message: format!(
                            "must name a program and its arguments, e.g. [\"python3\", \"controller.py\"], got {command:?}"
                        ),
                    });
                }
                (ControlLawConfig::External, gravity_model)
            }
        };
        let gravity_model = match (model, arm) {
            (None, arm) => arm,
            (Some(_), ArmModel::Urdf { .. }) => {
                return Err(v.invalid(
                    "controller.gravity_model",
                    "not with robot.urdf: the controller compensates with the robot's URDF",
                ));
            }
            (Some(m), ArmModel::Paper(_)) => ArmModel::Paper(ArmParams {
                masses_kg: v.pair(
                    "controller.gravity_model.masses_kg",
                    &m.masses_kg,
                    Check::Positive,
                )?,
                lengths_m: v.pair(
                    "controller.gravity_model.lengths_m",
                    &m.lengths_m,
                    Check::Positive,
                )?,
                gravity_mps2: v.scalar(
                    "controller.gravity_model.gravity_mps2",
                    m.gravity_mps2,
                    Check::NonNegative,
                )?,
            }),
        };
        Ok(ControllerConfig { law, gravity_model })
    }

    /// `[loop]`: rate, duration and RK4 substeps.
    fn loop_config(&self, v: &Validator) -> Result<LoopConfig, ConfigError> {
        let l = &self.loop_;
        let rate_hz = v.scalar("loop.rate_hz", l.rate_hz, Check::Positive)?;
        let duration_s = v.scalar("loop.duration_s", l.duration_s, Check::Positive)?;
        if !(1..=MAX_SUBSTEPS).contains(&l.integrator_substeps) {
            let n = l.integrator_substeps;
            let why = format!("must be from 1 to {MAX_SUBSTEPS}, got {n}");
            return Err(v.invalid("loop.integrator_substeps", why));
        }
        if rate_hz > 100_000.0 {
            return Err(v.invalid(
                "loop.rate_hz",
                format!(
                    "{} is above the supported 100000 Hz",
                    super::number(rate_hz)
                ),
            ));
        }
        let steps = duration_s * rate_hz;
        if !(0.5..=1e9).contains(&steps) {
            return Err(v.invalid(
                "loop.duration_s",
                format!(
                    "{} s at {} Hz gives {} steps; must be between 1 and 1e9",
                    super::number(duration_s),
                    super::number(rate_hz),
                    super::number(steps)
                ),
            ));
        }
        Ok(LoopConfig {
            rate_hz,
            duration_s,
            integrator_substeps: l.integrator_substeps,
        })
    }

    /// `[runtime]`: deadlines, watchdog, safe action, priorities, CPUs.
    fn runtime(&self, v: &Validator, robot: &Robot) -> Result<RuntimeConfig, ConfigError> {
        let rt = &self.runtime;
        let fraction = rt.torque_deadline_fraction;
        if !(fraction > 0.0 && fraction < 1.0) {
            return Err(v.invalid(
                "runtime.torque_deadline_fraction",
                format!("must be between 0 and 1 (exclusive), got {fraction}"),
            ));
        }
        for (field, p) in [
            ("runtime.fifo_priority", rt.fifo_priority),
            ("runtime.external_fifo_priority", rt.external_fifo_priority),
        ] {
            if p > 99 {
                return Err(v.invalid(field, format!("must be 0 (do not ask) or 1-99, got {p}")));
            }
        }
        let cpu = |field: &str, c: i64| -> Result<Option<usize>, ConfigError> {
            match c {
                -1 => Ok(None),
                c if (0..1024).contains(&c) => Ok(Some(c as usize)),
                c => Err(v.invalid(field, format!("must be a CPU number 0-1023 or -1, got {c}"))),
            }
        };
        for (field, ms) in [
            ("runtime.liveness_timeout_ms", rt.liveness_timeout_ms),
            ("runtime.startup_timeout_ms", rt.startup_timeout_ms),
        ] {
            // An hour at most: the processes count in ns.
            if !(1..=3_600_000).contains(&ms) {
                return Err(v.invalid(field, format!("must be 1 to 3600000 ms, got {ms}")));
            }
        }
        if rt.spin_us > 1_000_000 {
            return Err(v.invalid(
                "runtime.spin_us",
                format!("must be at most 1000000 µs, got {}", rt.spin_us),
            ));
        }
        let absurd = rt.absurd_torque_multiple;
        if !(absurd.is_finite() && absurd >= 1.0) {
            return Err(v.invalid(
                "runtime.absurd_torque_multiple",
                format!("must be finite and at least 1, got {absurd}"),
            ));
        }
        if rt.watchdog_periods == 0 {
            return Err(v.invalid("runtime.watchdog_periods", "must be at least 1, got 0"));
        }
        if rt.warmup_answers > 100_000 {
            return Err(v.invalid(
                "runtime.warmup_answers",
                format!("must be at most 100000, got {}", rt.warmup_answers),
            ));
        }
        let runtime = RuntimeConfig {
            watchdog_periods: rt.watchdog_periods,
            warmup_answers: rt.warmup_answers,
            safe_action: rt.safe_action,
            safe_damping: match (&rt.safe_damping, robot.arm) {
                (Some(d), _) => v.array("runtime.safe_damping", d, Check::NonNegative)?,
                (None, ArmModel::Paper(_)) => JointVec::from(PAPER_SAFE_DAMPING),
                (None, ArmModel::Urdf { .. }) => robot.torque_limits_nm.map(|l| 0.1 * l),
            },
            absurd_torque_multiple: absurd,
            mode: rt.mode,
            wake: match rt.wake {
                RawWake::Event => WakeMechanism::Event,
                RawWake::Spin => WakeMechanism::Spin,
                RawWake::SpinThenBlock => WakeMechanism::SpinThenBlock {
                    spin_us: rt.spin_us,
                },
            },
            torque_deadline_fraction: fraction,
            fifo_priority: (rt.fifo_priority > 0).then_some(rt.fifo_priority),
            external_fifo_priority: (rt.external_fifo_priority > 0)
                .then_some(rt.external_fifo_priority),
            plant_cpu: cpu("runtime.plant_cpu", rt.plant_cpu)?,
            controller_cpu: cpu("runtime.controller_cpu", rt.controller_cpu)?,
            lock_memory: rt.lock_memory,
            cpu_latency_zero: rt.cpu_latency_zero,
            liveness_timeout_ms: rt.liveness_timeout_ms,
            startup_timeout_ms: rt.startup_timeout_ms,
        };
        Ok(runtime)
    }
}

#[derive(Clone, Copy)]
enum Check {
    Finite,
    NonNegative,
    Positive,
}

impl Check {
    fn holds(self, x: f64) -> bool {
        match self {
            Check::Finite => x.is_finite(),
            Check::NonNegative => x.is_finite() && x >= 0.0,
            Check::Positive => x.is_finite() && x > 0.0,
        }
    }

    fn requirement(self) -> &'static str {
        match self {
            Check::Finite => "must be a finite number",
            Check::NonNegative => "must be finite and non-negative",
            Check::Positive => "must be finite and positive",
        }
    }
}

struct Validator<'a> {
    path: &'a Path,
    /// Joints of the arm: the length of every per-joint array.
    dof: usize,
}

impl Validator<'_> {
    /// Each of `q` within its joint's URDF `<limit>`: a pose the arm cannot
    /// take is no task for it. A continuous joint has none, and neither has
    /// a joint whose `<limit>` gives no range (lower ≥ upper: urdf-rs reads
    /// a missing lower and upper as 0 and 0). A wrong count of values is
    /// left to [`Validator::array`].
    fn within_limits(
        &self,
        field: &str,
        q: &[f64],
        limits: &[(String, f64, f64)],
    ) -> Result<(), ConfigError> {
        for (i, (x, (name, lo, hi))) in q.iter().zip(limits).enumerate() {
            if lo < hi && !(lo..=hi).contains(&x) {
                return Err(self.invalid(
                    &format!("{field}[{i}]"),
                    format!(
                        "{} is outside joint `{name}`'s <limit> [{lo}, {hi}] in the URDF",
                        super::number(*x)
                    ),
                ));
            }
        }
        Ok(())
    }

    fn invalid(&self, field: &str, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.to_owned(),
            field: field.to_owned(),
            message: message.into(),
        }
    }

    fn scalar(&self, field: &str, x: f64, check: Check) -> Result<f64, ConfigError> {
        if check.holds(x) {
            Ok(x)
        } else {
            let got = super::number(x);
            Err(self.invalid(field, format!("{}, got {got}", check.requirement())))
        }
    }

    /// A per-joint array: one value per joint, each passing `check`.
    fn array(&self, field: &str, xs: &[f64], check: Check) -> Result<JointVec, ConfigError> {
        let dof = self.dof;
        if xs.len() != dof {
            return Err(self.invalid(
                field,
                format!(
                    "expected {dof} values (one per joint), got {} ({xs:?})",
                    xs.len()
                ),
            ));
        }
        for (j, &x) in xs.iter().enumerate() {
            self.scalar(&format!("{field}[{j}]"), x, check)?;
        }
        Ok(JointVec::try_from_slice(xs).expect("dof ≤ MAX_JOINTS"))
    }

    /// A parameter of the paper's two links (section 4).
    fn pair(&self, field: &str, xs: &[f64], check: Check) -> Result<[f64; JOINTS], ConfigError> {
        let two = Validator {
            path: self.path,
            dof: JOINTS,
        };
        Ok(two.array(field, xs, check)?.pair())
    }
}

/// Each joint's name and URDF position limits, in the chain's order.
fn position_limits(chain: &npd_robot::Chain) -> Vec<(String, f64, f64)> {
    chain
        .joints
        .iter()
        .map(|j| (j.name.clone(), j.limits.lower, j.limits.upper))
        .collect()
}

/// toml's own messages span several lines with a source snippet; a user's
/// terminal wants one line with the line number and, where the span points
/// into a `key = value` line, the dotted field name.
fn one_line_toml_error(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().replace('\n', " ");
    let Some(span) = e.span() else {
        return msg;
    };
    let start = span.start.min(text.len());
    let line_no = text[..start].matches('\n').count() + 1;
    let line = text.lines().nth(line_no - 1).unwrap_or("");
    let field = line
        .split_once('=')
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('[') && !k.starts_with('#'));
    match field {
        Some(key) => {
            let table = text
                .lines()
                .take(line_no)
                .filter_map(|l| {
                    let l = l.trim();
                    l.strip_prefix('[')
                        .and_then(|l| l.strip_suffix(']'))
                        .map(str::trim)
                })
                .last();
            let dotted = table.map_or_else(|| key.to_owned(), |t| format!("{t}.{key}"));
            // An inline table's own error names it already (`controller = {…}`).
            match msg.starts_with(&format!("{dotted}:")) || msg.starts_with(&format!("{dotted}.")) {
                true => format!("line {line_no}: {msg}"),
                false => format!("line {line_no}: {dotted}: {msg}"),
            }
        }
        // An error of a whole table that names its key (`controller.ap: …`,
        // see `RawController`): the line of that key in the table.
        None => format!("line {}: {msg}", line_named(text, line_no, &msg)),
    }
}

/// The line of what `msg` names, `table.key: …` or `table: unknown field
/// `key`…`, for an error whose span is the table's header on `header`:
/// the key's line, in a sub-table of its own (`[controller.gravity_model]`)
/// where there is one; the header's line when the key is not found.
fn line_named(text: &str, header: usize, msg: &str) -> usize {
    let Some((dotted, rest)) = msg.split_once(": ") else {
        return header;
    };
    let parts: Vec<&str> = dotted.split('.').collect();
    let unknown = (rest.strip_prefix("unknown field `"))
        .and_then(|r| r.split_once('`'))
        .map(|(k, _)| k);
    // The longest prefix of the dotted name that has a header of its own.
    let (table, depth) = (1..=parts.len())
        .rev()
        .find_map(|k| {
            let name = format!("[{}]", parts[..k].join("."));
            let at = text.lines().position(|l| l.trim() == name)?;
            Some((at + 1, k))
        })
        .unwrap_or((header, 1));
    // The most precise name first: the dotted rest with the unknown field
    // (`gravity_model.zz`), the dotted rest, then its first part.
    let rest_of = parts[depth.min(parts.len())..].join(".");
    let full = match (rest_of.is_empty(), unknown) {
        (true, Some(u)) => u.to_owned(),
        (false, Some(u)) => format!("{rest_of}.{u}"),
        (_, None) => rest_of.clone(),
    };
    let first = parts.get(depth).copied().or(unknown).unwrap_or_default();
    [full.as_str(), rest_of.as_str(), first]
        .into_iter()
        .filter(|k| !k.is_empty())
        .find_map(|k| line_of_key(text, table, k))
        .unwrap_or(table)
}

/// The line (from 1) of `key = …` (or of a dotted `key.sub = …`) in the
/// table whose header is on line `header`, if it is there.
fn line_of_key(text: &str, header: usize, key: &str) -> Option<usize> {
    // `a . b` is `a.b`.
    let named = |k: &str| {
        let k: Vec<&str> = k.split('.').map(str::trim).collect();
        let k = k.join(".");
        k == key || k.strip_prefix(key).is_some_and(|r| r.starts_with('.'))
    };
    text.lines()
        .enumerate()
        .skip(header)
        .take_while(|(_, l)| !l.trim_start().starts_with('['))
        .find(|(_, l)| l.split_once('=').is_some_and(|(k, _)| named(k.trim())))
        .map(|(i, _)| i + 1)
}
