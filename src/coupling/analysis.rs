//! Analyses built on the coupled plant: trim (Section VI.B–C of the paper) and the time-domain
//! flutter sweep (Section VI.A).

use super::flutter::{growth_rate, onset, Growth, SweepPoint};
use super::plant::{CoupledPlant, PlantError, StaticOutcome};
use crate::config::{self, Config};
use crate::parallel::Par;
use crate::plant_io::{Plant, PlantInputs, PlantOutputs, StepContext};
use nalgebra::Vector3;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// Result of a trim.
#[derive(Debug, Clone, PartialEq)]
pub struct TrimResult {
    pub alpha_rad: f64,
    /// Elevator deflection, rad (when the config names one).
    pub elevator_rad: Option<f64>,
    /// Total lift minus weight at the solution, N.
    pub lift_residual_n: f64,
    pub weight_n: f64,
    /// Trim iterations (each a static aeroelastic solution).
    pub iterations: u32,
    pub last_static: StaticOutcome,
}

/// Total lift of every surface, N.
fn total_lift_n(plant: &CoupledPlant) -> f64 {
    (0..plant.uvlm().surface_count())
        .map(|s| plant.uvlm().surface_loads(s).lift_n)
        .sum()
}

/// Pitching moment (about +y of a) of the aerodynamic loads and the weight about `reference_a`.
fn pitching_moment_n_m(
    plant: &CoupledPlant,
    reference_a: Vector3<f64>,
    extra_mass_kg: f64,
    extra_mass_a: Vector3<f64>,
    gravity_a: Vector3<f64>,
) -> f64 {
    let uvlm = plant.uvlm();
    let mut m = Vector3::zeros();
    for s in 0..uvlm.surface_count() {
        let l = uvlm.surface_loads(s);
        m += l.moment_a + (uvlm.moment_reference_a(s) - reference_a).cross(&l.force_a);
    }
    if let Some((beam, _)) = plant.beam() {
        m += (beam.centre_of_mass_a() - reference_a).cross(&(gravity_a * beam.total_mass_kg()));
    }
    m += (extra_mass_a - reference_a).cross(&(gravity_a * extra_mass_kg));
    m.y
}

/// Finds the angle of attack (and, with `coupling.trim.elevator`, the elevator deflection that
/// zeroes the pitching moment about `coupling.trim.moment_reference_m`) at which the total lift
/// of the static aeroelastic solution balances the weight `(beam mass + extra mass) g`.
/// Secant iterations on α alone; Newton with a finite-difference Jacobian on (α, δ) with an
/// elevator. Each evaluation is a full nonlinear static aeroelastic solution, started from the
/// previous one.
pub fn trim(plant: &mut CoupledPlant) -> Result<TrimResult, PlantError> {
    let trim_cfg = plant
        .coupling()
        .trim
        .clone()
        .ok_or_else(|| PlantError::Trim {
            message: "the configuration has no [coupling.trim] section".into(),
        })?;
    let g = plant.flight().gravity_m_s2;
    let weight_n = (plant.structural_mass_kg() + trim_cfg.extra_mass_kg) * g;
    if weight_n <= 0.0 {
        return Err(PlantError::Trim {
            message: format!("nothing to balance: the weight is {weight_n} N"),
        });
    }
    let tolerance_n = trim_cfg.tolerance * weight_n;
    let elevator = match &trim_cfg.elevator {
        None => None,
        Some(name) => Some(
            plant
                .description()
                .controls
                .iter()
                .position(|c| &c.name == name)
                .ok_or_else(|| PlantError::Trim {
                    message: format!(
                        "coupling.trim.elevator names `{name}`, which is not a control"
                    ),
                })?,
        ),
    };
    let reference = Vector3::from(trim_cfg.moment_reference_m);
    let extra_at = Vector3::from(trim_cfg.extra_mass_position_m);
    let mut controls = [0.0; crate::plant_io::MAX_CONTROLS];

    // Residuals at (alpha, delta).
    let mut evaluate = |plant: &mut CoupledPlant,
                        alpha: f64,
                        delta: f64|
     -> Result<(f64, f64, StaticOutcome), PlantError> {
        plant.set_alpha0(alpha);
        if let Some(e) = elevator {
            controls[e] = delta;
            plant.set_controls(&controls);
        }
        let outcome = plant.solve_static()?;
        let gravity_a =
            super::motion::body_kinematics(alpha, &Default::default(), 1.0, g).gravity_a;
        let moment = pitching_moment_n_m(
            plant,
            reference,
            trim_cfg.extra_mass_kg,
            extra_at,
            gravity_a,
        );
        Ok((total_lift_n(plant) - weight_n, moment, outcome))
    };

    let max_iterations = 40;
    let mut alpha = plant.alpha0_rad();
    let mut delta = 0.0;
    let (mut f, mut mom, mut last) = evaluate(plant, alpha, delta)?;
    let step_alpha = 0.5f64.to_radians();
    let step_delta = 0.5f64.to_radians();
    let moment_scale = weight_n * plant.uvlm().reference_chord_m(0);
    let mut prev: Option<(f64, f64)> = None;
    for it in 1..=max_iterations {
        let moment_ok = elevator.is_none() || mom.abs() < trim_cfg.tolerance * moment_scale;
        if f.abs() < tolerance_n && moment_ok {
            return Ok(TrimResult {
                alpha_rad: alpha,
                elevator_rad: elevator.map(|_| delta),
                lift_residual_n: f,
                weight_n,
                iterations: it,
                last_static: last,
            });
        }
        if elevator.is_none() {
            // Secant on alpha (the first step a fixed increment).
            let next = match prev {
                Some((a0, f0)) if (f - f0).abs() > 0.0 => alpha - f * (alpha - a0) / (f - f0),
                _ => alpha + if f > 0.0 { -step_alpha } else { step_alpha },
            };
            prev = Some((alpha, f));
            alpha = next.clamp(-0.5, 0.5);
        } else {
            // Newton on (alpha, delta) with a forward-difference Jacobian.
            let (fa, ma, _) = evaluate(plant, alpha + step_alpha, delta)?;
            let (fd, md, _) = evaluate(plant, alpha, delta + step_delta)?;
            let j = nalgebra::Matrix2::new(
                (fa - f) / step_alpha,
                (fd - f) / step_delta,
                (ma - mom) / step_alpha,
                (md - mom) / step_delta,
            );
            let dx = j
                .lu()
                .solve(&nalgebra::Vector2::new(-f, -mom))
                .ok_or_else(|| PlantError::Trim {
                    message: "singular trim Jacobian (the elevator has no authority?)".into(),
                })?;
            alpha = (alpha + dx.x).clamp(-0.5, 0.5);
            delta += dx.y;
        }
        (f, mom, last) = evaluate(plant, alpha, delta)?;
    }
    Err(PlantError::Trim {
        message: format!(
            "no convergence in {max_iterations} iterations (alpha {:.3} deg, lift - weight {f:.3} N)",
            alpha.to_degrees()
        ),
    })
}

/// A flutter sweep's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct FlutterSweep {
    pub points: Vec<SweepPoint>,
    /// Interpolated onset `(speed m/s, frequency rad/s)`, if the growth rate changes sign.
    pub onset: Option<(f64, f64)>,
}

/// The response history of one speed of the sweep: the vertical displacement of the tracked
/// member's last node at every step, and the time step.
pub fn flutter_response(config: &Config) -> Result<(Vec<f64>, f64), PlantError> {
    let flutter = config
        .coupling
        .flutter
        .clone()
        .ok_or_else(|| PlantError::Config {
            origin: config.origin.clone(),
            message: "the flutter sweep needs a [coupling.flutter] section".into(),
        })?;
    let mut plant = CoupledPlant::new(config)?;
    plant.initialise()?;
    let node = {
        let (beam, _) = plant.beam().ok_or_else(|| PlantError::Config {
            origin: config.origin.clone(),
            message: "the flutter sweep needs a [structure]".into(),
        })?;
        let member = match &flutter.member {
            Some(name) => beam.member_index(name).ok_or_else(|| PlantError::Config {
                origin: config.origin.clone(),
                message: format!("coupling.flutter.member `{name}` is not a structure member"),
            })?,
            None => 0,
        };
        *beam.member_nodes(member).last().unwrap_or(&0)
    };
    plant.perturb_structure(Vector3::new(0.0, 0.0, flutter.perturbation_velocity_m_s))?;
    let dt = plant.dt_s();
    let steps = (flutter.duration_s / dt).ceil() as usize;
    let mut out = PlantOutputs::default();
    let inputs = PlantInputs::default();
    let mut history = Vec::with_capacity(steps);
    for _ in 0..steps {
        plant
            .step(&inputs, &mut out, StepContext::default())
            .map_err(|source| PlantError::Step {
                step: plant.step_index() + 1,
                source,
            })?;
        history.push(out.node_displacement_m[node][2]);
    }
    Ok((history, dt))
}

/// Time-domain flutter sweep: one coupled simulation per speed, the speeds claimed one at a
/// time by the threads of `par` (each simulation itself runs on one thread), each from the
/// static equilibrium at the config's α with a small velocity perturbation; the growth rate
/// of the tracked tip's vertical displacement at each speed; the onset where it changes sign.
/// `progress` is called after each speed.
pub fn flutter_sweep(
    text: &str,
    origin: &str,
    overrides: &[String],
    speeds_m_s: &[f64],
    mut par: Par<'_>,
    progress: &(dyn Fn() + Sync),
) -> Result<FlutterSweep, anyhow::Error> {
    let configs: Vec<Config> = speeds_m_s
        .iter()
        .map(|v| {
            let mut o = overrides.to_vec();
            o.push(format!("flight.airspeed_m_s={v}"));
            config::from_str_with_overrides(text, origin, &o)
        })
        .collect::<Result<_, _>>()?;
    let discard = configs[0]
        .coupling
        .flutter
        .as_ref()
        .map(|f| f.discard_s)
        .unwrap_or(0.0);
    let results: Vec<OnceLock<Result<Option<Growth>, PlantError>>> =
        (0..configs.len()).map(|_| OnceLock::new()).collect();
    let next = AtomicUsize::new(0);
    par.share(&|_| loop {
        let i = next.fetch_add(1, Ordering::Relaxed);
        let Some(cfg) = configs.get(i) else { break };
        let r = flutter_response(cfg).map(|(h, dt)| growth_rate(&h, dt, discard));
        let _ = results[i].set(r);
        progress();
    });
    let mut points = Vec::with_capacity(configs.len());
    for (v, r) in speeds_m_s.iter().zip(results) {
        let r = r.into_inner().expect("every speed ran");
        let growth = match r {
            Ok(g) => g,
            // A response that blows up numerically is beyond flutter: report it as growing fast.
            Err(PlantError::Step { .. }) => Some(Growth {
                growth_rate_1_s: f64::INFINITY,
                frequency_rad_s: f64::NAN,
                peaks: 0,
            }),
            Err(e) => return Err(e.into()),
        };
        points.push(SweepPoint {
            speed_m_s: *v,
            growth,
        });
    }
    let onset = onset(&points);
    Ok(FlutterSweep { points, onset })
}
