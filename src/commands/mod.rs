//! One module per `npd` subcommand: each turns validated arguments into work
//! and output. Errors go up as `anyhow` chains; `main` maps them to exit codes.

pub mod bench;
pub mod campaign;
pub mod export;
pub mod info;
pub mod progress;
pub mod recover;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod robot;
pub mod run;
pub mod sim;
pub mod tune;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use npd_log::format::meta;
use npd_log::join::StepJoin;
use npd_log::read::{LogOverview, LogReader, Message};
use npd_model::Config;
use npd_model::config::{ControlLawConfig, RawConfig, RawController};

/// Loads and validates a config; a [`npd_model::ConfigError`] stays at the
/// root of the chain, so `main` can give it exit status 2.
pub fn load_config(path: &Path) -> Result<Config> {
    Ok(Config::load(path)?)
}

/// Fails with exit status 2 for `[controller] kind = "external"`, for the
/// commands that run the built-in laws in-process.
pub fn require_builtin_law(cfg: &Config, path: &Path, command: &str) -> Result<()> {
    if cfg.controller.law.is_external() {
        return Err(npd_model::ConfigError::Invalid {
            path: path.to_owned(),
            field: "controller.kind".into(),
            message: format!(
                "\"external\" names a program of yours, which {command} cannot run (only `npd run` starts it)"
            ),
        }
        .into());
    }
    Ok(())
}

/// Refuses `other` (at `path`, given to `option`) when its arm has another
/// number of joints than `cfg`'s (`whose`, e.g. "the log's"): its gains or
/// its controller cannot drive that arm.
pub fn require_same_joints(
    (cfg, whose): (&Config, &str),
    other: &Config,
    path: &Path,
    option: &str,
) -> Result<()> {
    let (n, m) = (cfg.target_q.len(), other.target_q.len());
    if n != m {
        return Err(npd_model::ConfigError::Invalid {
            path: path.to_owned(),
            field: option.into(),
            message: format!("this config's arm has {m} joints, {whose} arm {n}"),
        }
        .into());
    }
    Ok(())
}

/// `npd sim` keeps every step of its trajectory in memory (about 1 KB a
/// step, twice that while the vector grows): a run that would need more
/// than the machine has available is refused by its duration (1e7 steps
/// reached 9.4 GB and 1e9 ended in an abort).
pub fn require_memory_for_steps(cfg: &Config, path: &Path) -> Result<()> {
    let steps = cfg.loop_.steps();
    let need = steps.saturating_mul(2 * std::mem::size_of::<npd_model::StepRecord>() as u64);
    match npd_realtime::rt::mem_available_bytes() {
        Some(available) if need > available => Err(npd_model::ConfigError::Invalid {
            path: path.to_owned(),
            field: "loop.duration_s".into(),
            message: format!(
                "{steps} steps keep about {:.1} GB of trajectory in memory, more than the {:.1} GB available: shorten the run, or run it with `npd run`, which streams every step to its log",
                need as f64 / 1e9,
                available as f64 / 1e9
            ),
        }
        .into()),
        _ => Ok(()),
    }
}

/// Creates `dir` (and parents), naming it on failure.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))
}

/// A bad command-line value: a [`npd_model::ConfigError`], so `main` exits 2.
pub fn bad_arg(flag: &str, message: String) -> anyhow::Error {
    npd_model::ConfigError::Invalid {
        path: PathBuf::from("command line"),
        field: flag.to_owned(),
        message,
    }
    .into()
}

/// Fails with [`bad_arg`] for the first `(flag, count)` that is 0.
pub fn check_counts(counts: &[(&str, usize)]) -> Result<()> {
    match counts.iter().find(|(_, n)| !(1..=MAX_COUNT).contains(n)) {
        Some((flag, n)) => Err(bad_arg(
            flag,
            format!("must be from 1 to {MAX_COUNT}, got {n}"),
        )),
        None => Ok(()),
    }
}

/// The largest count of tasks, samples, candidates or resamples: a
/// billion tasks filled the memory at 400 MB/s before the first result.
pub const MAX_COUNT: usize = 1_000_000;

/// `--uncertainty P` must lie in [0, 100) %.
pub fn check_uncertainty(p: f64) -> Result<()> {
    if p.is_finite() && (0.0..100.0).contains(&p) {
        Ok(())
    } else {
        Err(bad_arg(
            "--uncertainty",
            format!("must be between 0 and 100 %, got {p}"),
        ))
    }
}

/// `--max-overshoot PCT` must be a non-negative number.
pub fn check_max_overshoot(pct: f64) -> Result<()> {
    if pct.is_finite() && pct >= 0.0 {
        Ok(())
    } else {
        Err(bad_arg(
            "--max-overshoot",
            format!("must be a non-negative number, got {pct}"),
        ))
    }
}

/// A progress bar of `len` items on stderr: "LABEL [bar] POS/LEN UNIT ETA"
/// (`unit` may hold further template keys such as `{per_sec}`).
pub fn progress_bar(label: &str, len: usize, unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{label} {{bar:40}} {{pos}}/{{len}} {unit} {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Writes the config file `source` with its controller's gains replaced by
/// `gains` (kind included, gravity model kept) to `path`, after `header`.
pub fn write_config_with(
    source: &Path,
    path: &Path,
    header: &str,
    gains: &ControlLawConfig,
) -> Result<PathBuf> {
    let text =
        std::fs::read_to_string(source).with_context(|| format!("reading {}", source.display()))?;
    let mut raw = RawConfig::from_toml_str(&text, source)?;
    // A URDF named from the source's folder, named from the new file's.
    if let Some(urdf) = &raw.robot.urdf {
        let file = source.parent().unwrap_or(Path::new(".")).join(urdf);
        raw.robot.urdf = Some(path_from_config(path, &file)?);
    }
    let model = raw.controller.gravity_model().clone();
    raw.controller = match *gains {
        ControlLawConfig::Npd {
            ap,
            bp,
            ad,
            epsilon,
        } => RawController::Npd(npd_model::config::RawNpd {
            ap: ap.to_vec(),
            bp: bp.to_vec(),
            ad: ad.to_vec(),
            epsilon,
            gravity_model: model,
        }),
        ControlLawConfig::Pd { kp, kd } => RawController::Pd(npd_model::config::RawPd {
            kp: kp.to_vec(),
            kd: kd.to_vec(),
            gravity_model: model,
        }),
        ControlLawConfig::External => anyhow::bail!("npd tune tunes the built-in laws only"),
    };
    let body = toml::to_string(&raw).context("writing the tuned config")?;
    std::fs::write(path, header.to_owned() + &body)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path.to_owned())
}

/// What takes a log's messages as they stream by (see [`scan_log`]).
pub trait LogConsumer {
    /// The next message, in file order.
    fn message(&mut self, m: &Message);
    /// After the last message.
    fn end(&mut self) {}
}

/// Takes nothing: [`scan_log`] for the overview alone.
impl LogConsumer for () {
    fn message(&mut self, _: &Message) {}
}

/// The steps of a log as they stream by (states joined with their
/// torques), scored, and drawn when `curves` is there.
pub struct StepStream {
    join: StepJoin,
    /// The step metrics so far.
    pub score: npd_model::StepScore,
    /// The figures' curves so far.
    pub curves: Option<npd_report::report::Curves>,
}

impl StepStream {
    /// For a run of `cfg`; with the figures' curves when `curves`.
    pub fn new(cfg: &Config, curves: bool) -> StepStream {
        let (target, limits, period) = (
            cfg.target_q,
            cfg.robot.torque_limits_nm,
            cfg.loop_.period_s(),
        );
        StepStream {
            join: StepJoin::default(),
            score: npd_model::StepScore::new(target, limits, period),
            curves: curves.then(|| npd_report::report::Curves::new(target, limits, period)),
        }
    }
}

impl LogConsumer for StepStream {
    fn message(&mut self, m: &Message) {
        let (score, curves) = (&mut self.score, &mut self.curves);
        self.join.push(m, &mut |s| {
            score.step(&s);
            if let Some(c) = curves.as_mut() {
                c.step(&s);
            }
        });
    }

    fn end(&mut self) {
        let (score, curves) = (&mut self.score, &mut self.curves);
        self.join.finish(&mut |s| {
            score.step(&s);
            if let Some(c) = curves.as_mut() {
                c.step(&s);
            }
        });
    }
}

/// Reads a log in one streaming pass with `cfg` (the run's own, as `npd
/// run` summarises its log): its overview and the step metrics of its
/// trajectory.
pub fn stream_steps(path: &Path, cfg: &Config) -> Result<(LogOverview, StepStream)> {
    let mut reader = LogReader::open(path)?;
    let mut steps = StepStream::new(cfg, false);
    while let Some(m) = reader.next_message()? {
        steps.message(&m);
    }
    steps.end();
    Ok((reader.finish()?, steps))
}

/// The config a log's run used, with the duration it ran.
fn run_config(o: &LogOverview, path: &Path) -> Result<Config> {
    let cfg = o.config(path)?;
    Ok(
        match o
            .metadata
            .get(meta::DURATION_S)
            .and_then(|d| d.parse::<f64>().ok())
        {
            Some(d) => cfg.with_duration(d, &path.display().to_string())?,
            None => cfg,
        },
    )
}

/// Reads a log of `npd run` in one streaming pass, feeding each message to
/// the consumer `make` builds from the overview so far and the run's config
/// (made once the config is known: at the first message, since the
/// metadata comes first); fails with one line when the file is not such a
/// log. Errors come in the order of a whole read: the file's, then missing
/// topics, then the config, then `make`'s. A log whose config comes after
/// its first message (none that `npd run` writes) is read twice.
pub fn scan_log<C: LogConsumer>(
    path: &Path,
    mut make: impl FnMut(&LogOverview, &Config) -> Result<C>,
) -> Result<(LogOverview, Config, C)> {
    let mut r = LogReader::open(path)?;
    let mut consumer = None;
    let mut late = false;
    while let Some(m) = r.next_message()? {
        if consumer.is_none() && !late {
            match run_config(r.overview(), path).and_then(|cfg| make(r.overview(), &cfg)) {
                Ok(c) => consumer = Some(c),
                Err(_) => late = true,
            }
        }
        if let Some(c) = &mut consumer {
            c.message(&m);
        }
    }
    let overview = r.finish()?;
    overview.require_loop_topics(path)?;
    let cfg = run_config(&overview, path)?;
    let consumer = match consumer {
        Some(mut c) => {
            c.end();
            c
        }
        None => {
            let mut c = make(&overview, &cfg)?;
            if late {
                let mut r = LogReader::open(path)?;
                while let Some(m) = r.next_message()? {
                    c.message(&m);
                }
            }
            c.end();
            c
        }
    };
    Ok((overview, cfg, consumer))
}

/// "finished" or a sentence on how much of an unfinished log was recovered.
pub fn recovery_note(log: &LogOverview) -> Option<String> {
    if let Some(r) = &log.recovery {
        let get = |k: &str| r.get(k).map_or("?", String::as_str);
        let skipped = get(meta::recovery::SKIPPED);
        return Some(format!(
            "rebuilt by npd recover from {}{}: {} steps in {} complete chunks{}",
            get(meta::recovery::SOURCE),
            if skipped.is_empty() {
                " (its recorder stopped without closing it)"
            } else {
                ""
            },
            log.states,
            get(meta::recovery::CHUNKS),
            if skipped.is_empty() {
                String::new()
            } else {
                format!("; DAMAGED parts skipped: {skipped}")
            }
        ));
    }
    (!log.finished).then(|| {
        format!(
            "the log is unfinished (its recorder stopped without closing it): recovered {} steps up to the last complete chunk",
            log.states
        )
    })
}

/// `--budget` of `npd tune` and `npd campaign`: a budget below one
/// generation of a search would search nothing and report the centre of
/// the gains' range as tuned.
pub fn check_search_budget(
    budget: usize,
    laws: &[npd_analysis::tune::Law],
    dof: usize,
) -> Result<()> {
    for law in laws {
        let least = law.first_population(dof);
        if budget < least {
            let why = format!(
                "{budget} is below one generation of the {} search on {dof} joints ({least} candidates)",
                law.name()
            );
            return Err(bad_arg("--budget", why));
        }
    }
    Ok(())
}

/// `file`'s path as the config at `config` names it (from the config's
/// folder): relative where it lies in that folder or below it, else
/// absolute (a config copied elsewhere, as a tuned one often is, still
/// finds it).
pub fn path_from_config(config: &Path, file: &Path) -> Result<String> {
    // As named, not resolved: a link in the folder stays a link there.
    let file = std::path::absolute(file).with_context(|| format!("{}", file.display()))?;
    let parent = (config.parent())
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let folder = std::path::absolute(parent)
        .with_context(|| format!("the folder {} of {}", parent.display(), config.display()))?;
    let path = match file.strip_prefix(&folder) {
        Ok(inside) => inside.to_owned(),
        Err(_) => file,
    };
    path.to_str()
        .map(str::to_owned)
        .with_context(|| format!("{} is not UTF-8", path.display()))
}
