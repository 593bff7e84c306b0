//! `aeroplant aero CONFIG [--alpha-deg A] [--json]`: steady vortex-lattice solution of the
//! rigid configuration at its flight condition.
//!
//! The steady wake has the configured rows, each as long as the time step of `static` and
//! `simulate` convects ([`crate::coupling::plant::time_step_s`]: `coupling.dt_s`, or
//! `coupling.dt_panel_chords` root panel chords of the first surface, by default one), ended by
//! a horseshoe when `aero.wake_horseshoe = true`. The reference chord sets the moment
//! coefficient only.
//! `--json` prints `{"cl":…,"surfaces":[{"name":…,"cl":…,"cd_induced":…,"cm":…}]}`, where the top
//! `cl` is the total lift over `q S` with `S` the reference area of the first surface.

use super::ConfigArgs;
use crate::aero::{FlowState, Uvlm};
use anyhow::Context;

/// Arguments of `aeroplant aero`.
#[derive(Debug, Clone, clap::Args)]
pub struct AeroArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Override the angle of attack of `[flight]`, degrees.
    #[arg(long = "alpha-deg", value_name = "A", allow_hyphen_values = true)]
    pub alpha_deg: Option<f64>,
}

/// Runs the command.
pub fn run(args: &AeroArgs) -> anyhow::Result<()> {
    let cfg = args.config.load()?;
    let aero = cfg
        .aero
        .as_ref()
        .with_context(|| format!("{}: the aero command needs an [aero] section", cfg.origin))?;
    let flight = cfg
        .flight
        .with_context(|| format!("{}: the aero command needs a [flight] section", cfg.origin))?;
    let alpha_rad = match args.alpha_deg {
        Some(a) if a.is_finite() && a.abs() <= 90.0 => a.to_radians(),
        Some(a) => {
            anyhow::bail!("--alpha-deg must be a finite number of degrees within ±90 (got {a})")
        }
        None => flight.alpha_rad,
    };
    let mut uvlm = Uvlm::new(aero, &flight)?;
    let flow = FlowState::at_alpha(&flight, alpha_rad);
    let dt_s = crate::coupling::plant::time_step_s(&cfg.coupling, &flight, &uvlm);
    uvlm.solve_steady(&flow, dt_s)?;
    let q = 0.5 * flight.air_density_kg_m3 * flight.airspeed_m_s * flight.airspeed_m_s;
    let total_lift: f64 = (0..uvlm.surface_count())
        .map(|s| uvlm.surface_loads(s).lift_n)
        .sum();
    let cl = total_lift / (q * uvlm.reference_area_m2(0));
    if args.config.json {
        let surfaces: Vec<serde_json::Value> = (0..uvlm.surface_count())
            .map(|s| {
                let l = uvlm.surface_loads(s);
                serde_json::json!({
                    "name": uvlm.surface_name(s),
                    "cl": l.cl,
                    "cd_induced": l.cd_induced,
                    "cm": l.cm,
                })
            })
            .collect();
        println!("{}", serde_json::json!({ "cl": cl, "surfaces": surfaces }));
    } else {
        println!(
            "{} at V = {} m/s, alpha = {:.3} deg",
            cfg.title,
            flight.airspeed_m_s,
            alpha_rad.to_degrees()
        );
        println!(
            "{:<16} {:>6} {:>10} {:>10} {:>12} {:>10} {:>12}",
            "surface", "panels", "area m2", "cl", "cd_induced", "cm", "lift N"
        );
        for s in 0..uvlm.surface_count() {
            let l = uvlm.surface_loads(s);
            let (m, n) = uvlm.grid_shape(s);
            println!(
                "{:<16} {:>6} {:>10.4} {:>10.5} {:>12.6} {:>10.5} {:>12.4}",
                uvlm.surface_name(s),
                m * n,
                uvlm.reference_area_m2(s),
                l.cl,
                l.cd_induced,
                l.cm,
                l.lift_n
            );
        }
        println!("total cl (over the first surface's area) = {cl:.5}");
    }
    Ok(())
}
