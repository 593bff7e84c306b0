//! TEST FIXTURE ONLY, never the product's plant: a linear single-degree-of-freedom bending model
//! of a wing tip, used to exercise the executive and the IPC before the coupled plant lands.
//!
//! Tip deflection q (m, +z) obeys the modal equation of a single bending mode
//! (Wright & Cooper, *Introduction to Aircraft Aeroelasticity and Loads*, 2nd ed., Eq. (1.1)
//! with modal force):
//!
//!   q'' + 2 ζ ω q' + ω² q = b_gust w(t) + b_control Σ_k δ_k
//!
//! with w(t) the vertical gust at the wing (x = 0 of G): constant, or the "1 − cos" shape of
//! [`aeroplant::plant_io::GustKind::OneMinusCosine`] with ξ = front_x + V t. Integrated with the
//! Newmark average-acceleration rule (γ = 1/2, β = 1/4; Newmark 1959), exact for the static limit.
#![allow(dead_code)]

use aeroplant::plant_io::*;

pub struct BendingPlant {
    desc: PlantDescription,
    pub omega_rad_s: f64,
    pub zeta: f64,
    /// Modal force per unit gust velocity, m/s² per m/s.
    pub b_gust: f64,
    /// Modal force per radian of control deflection, m/s² per rad.
    pub b_control: f64,
    pub airspeed_m_s: f64,
    q: f64,
    qd: f64,
    qdd: f64,
    step: u64,
    /// Called inside every step (e.g. to advance a mock clock by a compute time).
    pub on_step: Option<Box<dyn FnMut() + Send>>,
}

impl BendingPlant {
    pub fn new(dt_s: f64) -> Self {
        Self {
            desc: PlantDescription {
                dt_s,
                surfaces: vec!["wing".into()],
                controls: vec![
                    ControlDescription { name: "aileron".into(), min_rad: -0.35, max_rad: 0.35 },
                    ControlDescription { name: "flap".into(), min_rad: -0.35, max_rad: 0.35 },
                ],
                node_count: 3,
                max_gust_m_s: 20.0,
            },
            omega_rad_s: 2.0 * std::f64::consts::PI * 1.0,
            zeta: 0.3,
            b_gust: 2.0,
            b_control: 40.0,
            airspeed_m_s: 25.0,
            q: 0.0,
            qd: 0.0,
            qdd: 0.0,
            step: 0,
            on_step: None,
        }
    }

    /// Static tip deflection under a constant gust `w` and a constant total deflection `delta`.
    pub fn static_deflection(&self, w_m_s: f64, delta_rad: f64) -> f64 {
        (self.b_gust * w_m_s + self.b_control * delta_rad) / (self.omega_rad_s * self.omega_rad_s)
    }

    fn gust_at(&self, g: &GustCommand, t_s: f64) -> f64 {
        match g.kind {
            GustKind::None => 0.0,
            GustKind::Constant => g.amplitude_m_s,
            GustKind::OneMinusCosine => {
                let xi = g.front_x_m + self.airspeed_m_s * t_s;
                if (0.0..=g.length_m).contains(&xi) {
                    0.5 * g.amplitude_m_s * (1.0 - (2.0 * std::f64::consts::PI * xi / g.length_m).cos())
                } else {
                    0.0
                }
            }
        }
    }
}

impl Plant for BendingPlant {
    fn description(&self) -> &PlantDescription {
        &self.desc
    }

    fn step(&mut self, inputs: &PlantInputs, out: &mut PlantOutputs) -> Result<(), StepError> {
        if let Some(f) = self.on_step.as_mut() {
            f();
        }
        let dt = self.desc.dt_s;
        let n = self.step + 1;
        let t = n as f64 * dt;
        let delta: f64 = inputs.control_deflection_rad[..2].iter().sum();
        let f = self.b_gust * self.gust_at(&inputs.gust, t) + self.b_control * delta;
        let (c, k) = (2.0 * self.zeta * self.omega_rad_s, self.omega_rad_s * self.omega_rad_s);
        let (g, b) = (0.5, 0.25);
        let x_pred = self.q + dt * self.qd + (0.5 - b) * dt * dt * self.qdd;
        let v_pred = self.qd + (1.0 - g) * dt * self.qdd;
        let a = (f - c * v_pred - k * x_pred) / (1.0 + g * dt * c + b * dt * dt * k);
        self.q = x_pred + b * dt * dt * a;
        self.qd = v_pred + g * dt * a;
        self.qdd = a;
        self.step = n;
        if !self.q.is_finite() {
            return Err(StepError::NonFinite { stage: Stage::Structure });
        }
        out.step = n;
        out.time_s = t;
        out.surface_count = 1;
        out.surfaces[0].tip_displacement_m = [0.0, 0.0, self.q];
        out.surfaces[0].cl = 0.5 + 0.01 * self.q;
        out.node_count = 3;
        for i in 0..3 {
            let s = i as f64 / 2.0;
            out.node_displacement_m[i] = [0.0, 0.0, self.q * s * s];
            out.node_rotation_rad[i] = [self.q * s, 0.0, 0.0];
        }
        out.stage_times = StageTimes { aero_solve_ns: 1000, wake_ns: 100, structure_ns: 500 };
        Ok(())
    }
}

/// Builds a validated `[server]` section from TOML text.
pub fn server_config(toml_text: &str) -> aeroplant::config::server::ServerConfig {
    let raw: aeroplant::config::server::RawServer = toml::from_str(toml_text).expect("server toml");
    let mut v = aeroplant::config::Violations::new();
    aeroplant::config::server::validate(Some(&raw), "server", &mut v).unwrap_or_else(|| panic!("{v}"))
}
