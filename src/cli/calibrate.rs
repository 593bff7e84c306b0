//! `aeroplant calibrate`: the start-up calibration. It steps the coupled plant in
//! `fast` mode for a few hundred steps at each of a shrinking sequence of wake extents and picks
//! the longest wake whose p99.9 step compute time stays under a fraction of `dt`, then prints
//! the `--set` overrides that select it (for `serve`, `simulate` or any other subcommand).
//!
//! The wake extent is what sets the cost of a UVLM step (every wake segment acts on every
//! collocation point, and with a free wake on every wake point); the opening parameter θ is kept
//! at the configured value, because larger θ trades the treecode's tested accuracy (0.1% of the
//! largest velocity at the default, `src/aero/treecode/`) for speed, which a calibration
//! should not do behind the user's back. Near and far (coarse) rows shrink by the same factor,
//! so the near wake keeps its share of the length. It measures the machine it runs on, as loaded
//! at the time: a shared or loaded machine calibrates shorter, which is the point.

use super::ConfigArgs;
use crate::parallel::{self, Par};
use crate::plant_io::{Plant, PlantInputs, PlantOutputs, StepContext};
use crate::timing::{MonotonicClock, Percentiles};
use anyhow::{bail, Context};
use serde_json::json;
use std::time::Instant;

/// `aeroplant calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Fraction of dt that the p99.9 step compute time must stay under, in (0, 1].
    #[arg(long, default_value_t = 0.5)]
    pub fraction: f64,
    /// Timed steps per candidate wake (after 20 untimed warm-up steps), 10 to 100000.
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
}

/// Shrink factor between candidates.
const SHRINK: f64 = 0.8;
/// Untimed steps before each candidate's timed ones.
const WARM_UP_STEPS: usize = 20;

/// One measured wake extent.
struct Candidate {
    wake_rows: usize,
    far_wake_rows: usize,
    p50_ms: f64,
    p99_ms: f64,
    p99_9_ms: f64,
    max_ms: f64,
    fits: bool,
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
    let base = args.cfg.load()?;
    let Some(aero) = base.aero.as_ref() else {
        bail!(
            "{}: calibrate needs an [aero] section (the wake is what it sizes)",
            args.cfg.config.display()
        );
    };
    let (near0, far0) = (aero.wake_rows, aero.far_wake_rows);
    let mut factor = 1.0f64;
    let mut tried: Vec<(usize, usize)> = Vec::new();
    let mut candidates = Vec::new();
    let mut dt_s = 0.0;
    loop {
        let near = ((near0 as f64 * factor).round() as usize).max(1);
        let far = (far0 as f64 * factor).round() as usize;
        if !tried.contains(&(near, far)) {
            tried.push((near, far));
            let c = measure(args, near, far, &mut dt_s)?;
            eprintln!(
                "wake {near} full + {far} coarse rows: step p50 {:.3} ms, p99.9 {:.3} ms, max {:.3} ms ({} {:.3} ms)",
                c.p50_ms,
                c.p99_9_ms,
                c.max_ms,
                if c.fits { "fits" } else { "over" },
                args.fraction * dt_s * 1e3
            );
            let fits = c.fits;
            candidates.push(c);
            if fits {
                break;
            }
        }
        if near == 1 && far == 0 {
            break;
        }
        factor *= SHRINK;
    }
    let chosen = candidates.iter().find(|c| c.fits);
    let overrides = chosen.map(|c| {
        vec![
            format!("aero.wake_rows={}", c.wake_rows),
            format!("aero.far_wake_rows={}", c.far_wake_rows),
        ]
    });
    if args.cfg.json {
        let out = json!({
            "config": args.cfg.config.display().to_string(),
            "dt_s": dt_s,
            "fraction": args.fraction,
            "steps": args.steps,
            "candidates": candidates.iter().map(|c| json!({
                "wake_rows": c.wake_rows,
                "far_wake_rows": c.far_wake_rows,
                "p50_ms": c.p50_ms,
                "p99_ms": c.p99_ms,
                "p99_9_ms": c.p99_9_ms,
                "max_ms": c.max_ms,
                "fits": c.fits,
            })).collect::<Vec<_>>(),
            "chosen": chosen.map(|c| json!({
                "wake_rows": c.wake_rows,
                "far_wake_rows": c.far_wake_rows,
                "p99_9_ms": c.p99_9_ms,
                "overrides": overrides.clone().unwrap_or_default(),
            })),
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        match (chosen, &overrides) {
            (Some(c), Some(o)) => println!(
                "chose {} full + {} coarse wake rows: p99.9 {:.3} ms <= {:.2} x dt ({:.3} ms); use --set {} --set {}",
                c.wake_rows,
                c.far_wake_rows,
                c.p99_9_ms,
                args.fraction,
                dt_s * 1e3,
                o[0],
                o[1]
            ),
            _ => println!(
                "no wake extent fits: even a single wake row takes p99.9 above {:.2} x dt ({:.3} ms) on this machine",
                args.fraction,
                dt_s * 1e3
            ),
        }
    }
    Ok(())
}

/// Builds the plant with `near` full and `far` coarse rows and times `args.steps` steps.
fn measure(
    args: &CalibrateArgs,
    near: usize,
    far: usize,
    dt_s: &mut f64,
) -> anyhow::Result<Candidate> {
    let mut overrides = args.cfg.overrides.clone();
    overrides.push(format!("aero.wake_rows={near}"));
    overrides.push(format!("aero.far_wake_rows={far}"));
    let cfg = crate::config::load_with_overrides(&args.cfg.config, &overrides)?;
    let mut plant = crate::coupling::build(&cfg)
        .with_context(|| format!("building the plant with {near} + {far} wake rows"))?;
    *dt_s = plant.dt_s();
    let inputs = PlantInputs::default();
    let mut out = PlantOutputs::default();
    let mut team = parallel::team_for(plant.threads());
    for k in 0..WARM_UP_STEPS {
        plant
            .step(
                &inputs,
                &mut out,
                StepContext::new(Par::optional(team.as_mut()), &MonotonicClock),
            )
            .map_err(|e| anyhow::anyhow!("warm-up step {k}: {e:?}"))?;
    }
    let mut t_ms = Vec::with_capacity(args.steps);
    for k in 0..args.steps {
        let t0 = Instant::now();
        plant
            .step(
                &inputs,
                &mut out,
                StepContext::new(Par::optional(team.as_mut()), &MonotonicClock),
            )
            .map_err(|e| anyhow::anyhow!("step {k}: {e:?}"))?;
        t_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let p = Percentiles::of_samples(&mut t_ms);
    Ok(Candidate {
        wake_rows: near,
        far_wake_rows: far,
        p50_ms: p.p50,
        p99_ms: p.p99,
        p99_9_ms: p.p99_9,
        max_ms: p.max,
        fits: p.p99_9 <= args.fraction * *dt_s * 1e3,
    })
}
