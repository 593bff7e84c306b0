//! `aeroplant calibrate`: the start-up calibration ([`crate::server::calibrate`]) on its own: it
//! prints what it measured and the `--set` overrides that select the chosen wake (for `serve`,
//! `simulate` or any other subcommand). `serve --calibrate` (or `server.calibrate = true`) runs
//! the same calibration before serving and applies it.

use super::ConfigArgs;
use crate::server::{Calibration, CalibrationOptions};
use anyhow::bail;

/// `aeroplant calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Fraction of dt that the p99.9 step compute time must stay under, in (0, 1].
    #[arg(long, default_value_t = crate::config::server::DEFAULT_CALIBRATE_FRACTION)]
    pub fraction: f64,
    /// Timed steps per candidate wake (after 20 untimed warm-up steps), 10 to 100000.
    #[arg(long, default_value_t = crate::config::server::DEFAULT_CALIBRATE_STEPS)]
    pub steps: usize,
    /// Loosest treecode error tolerance the calibration may choose for a free wake (default:
    /// `server.calibrate_max_treecode_tolerance`, absent: keep the configured tolerance).
    #[arg(long, value_name = "TOL")]
    pub max_treecode_tolerance: Option<f64>,
}

pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    if !(args.fraction > 0.0 && args.fraction <= 1.0) {
        bail!(
            "--fraction must be in (0, 1] (got {}): the p99.9 step must fit in that share of dt",
            args.fraction
        );
    }
    if !(10..=100_000).contains(&args.steps) {
        bail!(
            "--steps must be between 10 and 100000 (got {}): enough steps for a p99.9",
            args.steps
        );
    }
    if let Some(t) = args.max_treecode_tolerance {
        if !(t.is_finite() && (0.0..=0.1).contains(&t)) {
            bail!("--max-treecode-tolerance must be between 0 and 0.1 (got {t})");
        }
    }
    let config = args.cfg.load()?;
    if config.aero.is_none() {
        bail!(
            "{}: calibrate needs an [aero] section (the wake is what it sizes)",
            args.cfg.config.display()
        );
    }
    let opts = CalibrationOptions {
        fraction: args.fraction,
        steps: args.steps,
        max_treecode_tolerance: args
            .max_treecode_tolerance
            .or(config.server.calibrate_max_treecode_tolerance),
    };
    let cal = crate::server::calibrate(&config, &opts, |c, dt_s| {
        eprintln!(
            "{}",
            super::server::candidate_line(c, args.fraction * dt_s * 1e3)
        );
    })?;
    if args.cfg.json {
        let mut out = cal.json();
        out["config"] = args.cfg.config.display().to_string().into();
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{}", text(&cal));
    }
    Ok(())
}

/// The chosen wake as a person reads it, with the overrides to pass on.
fn text(cal: &Calibration) -> String {
    let o = cal.overrides();
    if o.is_empty() {
        return cal.summary_line();
    }
    let sets: Vec<String> = o.iter().map(|s| format!("--set {s}")).collect();
    format!("{}\nuse {}", cal.summary_line(), sets.join(" "))
}
