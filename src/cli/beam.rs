//! `aeroplant modes` and `aeroplant static`: vibration modes and nonlinear statics of the
//! `[structure]` of a configuration (any `[aero]` section is ignored).

use super::ConfigArgs;
use crate::structure::{modes, Beam, BeamState, BodyMotion, NodalLoads, StaticSolver};
use anyhow::Context;
use nalgebra::Vector3;

/// `aeroplant modes CONFIG [--count N] [--json]`.
#[derive(Debug, Clone, clap::Args)]
pub struct ModesArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Number of modes to print (lowest first).
    #[arg(long, default_value_t = 10)]
    pub count: usize,
}

/// `aeroplant static CONFIG [--json]`.
#[derive(Debug, Clone, clap::Args)]
pub struct StaticArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
}

fn load_beam(args: &ConfigArgs) -> anyhow::Result<(crate::config::Config, Beam)> {
    let config = args.load()?;
    let structure = config
        .structure
        .as_ref()
        .with_context(|| format!("{}: no [structure] section", config.origin))?;
    let beam = Beam::from_config(structure)?;
    Ok((config, beam))
}

/// Prints the lowest modes of the undeformed structure. With a free body
/// (`coupling.motion.kind = "free"`) the clamps are released: the structure is free-free, and its
/// six rigid-body modes come first at zero frequency.
pub fn run_modes(args: &ModesArgs) -> anyhow::Result<()> {
    let (config, beam) = load_beam(&args.config)?;
    let beam = match (config.coupling.motion, config.structure.as_ref()) {
        (crate::config::coupling::Motion::Free, Some(structure)) => {
            Beam::from_config(&crate::structure::free_body::unclamped_config(structure))?
        }
        _ => beam,
    };
    let state = BeamState::undeformed(&beam);
    let modes = modes::compute(&beam, &state, args.count)?;
    if args.config.json {
        let list: Vec<serde_json::Value> = modes
            .iter()
            .map(|m| {
                serde_json::json!({
                    "frequency_hz": m.frequency_hz,
                    "frequency_rad_s": m.frequency_rad_s,
                })
            })
            .collect();
        println!("{}", serde_json::json!({ "modes": list }));
    } else {
        println!(
            "{:>4}  {:>14}  {:>14}",
            "mode", "frequency_hz", "frequency_rad_s"
        );
        for (i, m) in modes.iter().enumerate() {
            println!(
                "{:>4}  {:>14.6}  {:>14.6}",
                i + 1,
                m.frequency_hz,
                m.frequency_rad_s
            );
        }
    }
    Ok(())
}

/// Solves the static equilibrium under the applied loads and the weight (gravity from
/// `[flight]` along −z of a, the body frame held level; none without `[flight]`) and prints each
/// member's last node.
pub fn run_static(args: &StaticArgs) -> anyhow::Result<()> {
    let (config, beam) = load_beam(&args.config)?;
    let gravity_m_s2 = config.flight.map(|f| f.gravity_m_s2).unwrap_or(0.0);
    let body = BodyMotion::at_rest(Vector3::new(0.0, 0.0, -gravity_m_s2));
    let mut state = BeamState::undeformed(&beam);
    let mut solver = StaticSolver::new(&beam, beam.static_solver_config().into());
    let report = solver
        .solve(
            &beam,
            &mut state,
            &NodalLoads::zeros(beam.node_count()),
            &body,
        )
        .with_context(|| format!("{}: static solve", config.origin))?;
    let members: Vec<(String, Vector3<f64>, Vector3<f64>)> = (0..beam.member_count())
        .map(|m| {
            let last = *beam.member_nodes(m).last().unwrap_or(&0);
            (
                beam.member_name(m).to_string(),
                state.position_a(last),
                state.displacement_a(last),
            )
        })
        .collect();
    if args.config.json {
        let list: Vec<serde_json::Value> = members
            .iter()
            .map(|(name, p, d)| {
                serde_json::json!({
                    "name": name,
                    "end_position_m": [p.x, p.y, p.z],
                    "end_displacement_m": [d.x, d.y, d.z],
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "converged": true,
                "iterations": report.iterations,
                "members": list,
            })
        );
    } else {
        println!(
            "converged in {} Newton iterations (residual norm {:.3e})",
            report.iterations, report.residual_norm
        );
        println!(
            "{:<16} {:>34} {:>34}",
            "member", "end position x, y, z (m)", "end displacement x, y, z (m)"
        );
        for (name, p, d) in &members {
            println!(
                "{:<16} {:>10.5} {:>11.5} {:>11.5} {:>11.5} {:>11.5} {:>11.5}",
                name, p.x, p.y, p.z, d.x, d.y, d.z
            );
        }
    }
    Ok(())
}
