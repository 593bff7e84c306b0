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

/// A stand-in for the plant's second step thread as the executive watches it: its CPU clock
/// is whatever the test sets (`StepThreads::cpu_ns`); its jobs run on the calling thread.
pub struct MockWorker {
    pub cpu_ns: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl aeroplant::parallel::Team for MockWorker {
    fn threads(&self) -> usize {
        2
    }
    fn fork_join(&mut self, other: &mut (dyn FnMut() + Send), mine: &mut dyn FnMut()) {
        mine();
        other();
    }
    fn share(&mut self, job: &(dyn Fn(aeroplant::parallel::End) + Sync)) {
        job(aeroplant::parallel::End::Front);
    }
}

impl aeroplant::parallel::StepThreads for MockWorker {
    fn cpu_ns(&self) -> Option<u64> {
        Some(self.cpu_ns.load(std::sync::atomic::Ordering::SeqCst))
    }
    fn takeovers(&self) -> u64 {
        0
    }
}

impl BendingPlant {
    pub fn new(dt_s: f64) -> Self {
        Self {
            desc: PlantDescription {
                dt_s,
                surfaces: vec!["wing".into()],
                controls: vec![
                    ControlDescription {
                        name: "aileron".into(),
                        min_rad: -0.35,
                        max_rad: 0.35,
                        held_rad: 0.0,
                    },
                    ControlDescription {
                        name: "flap".into(),
                        min_rad: -0.35,
                        max_rad: 0.35,
                        held_rad: 0.0,
                    },
                ],
                engines: Vec::new(),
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
                    0.5 * g.amplitude_m_s
                        * (1.0 - (2.0 * std::f64::consts::PI * xi / g.length_m).cos())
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

    fn step(
        &mut self,
        inputs: &PlantInputs,
        out: &mut PlantOutputs,
        _ctx: StepContext<'_>,
    ) -> Result<(), StepError> {
        if let Some(f) = self.on_step.as_mut() {
            f();
        }
        let dt = self.desc.dt_s;
        let n = self.step + 1;
        let t = n as f64 * dt;
        let delta: f64 = inputs.control_deflection_rad[..2].iter().sum();
        let f = self.b_gust * self.gust_at(&inputs.gust, t) + self.b_control * delta;
        let (c, k) = (
            2.0 * self.zeta * self.omega_rad_s,
            self.omega_rad_s * self.omega_rad_s,
        );
        let (g, b) = (0.5, 0.25);
        let x_pred = self.q + dt * self.qd + (0.5 - b) * dt * dt * self.qdd;
        let v_pred = self.qd + (1.0 - g) * dt * self.qdd;
        let a = (f - c * v_pred - k * x_pred) / (1.0 + g * dt * c + b * dt * dt * k);
        self.q = x_pred + b * dt * dt * a;
        self.qd = v_pred + g * dt * a;
        self.qdd = a;
        self.step = n;
        if !self.q.is_finite() {
            return Err(StepError::NonFinite {
                stage: Stage::Structure,
            });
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
        out.stage_times = StageTimes {
            aero_solve_ns: 1000,
            wake_ns: 100,
            structure_ns: 500,
        };
        Ok(())
    }
}

/// Builds a validated `[server]` section from TOML text.
pub fn server_config(toml_text: &str) -> aeroplant::config::server::ServerConfig {
    let raw: aeroplant::config::server::RawServer = toml::from_str(toml_text).expect("server toml");
    let mut v = aeroplant::config::Violations::new();
    aeroplant::config::server::validate(Some(&raw), "server", &mut v)
        .unwrap_or_else(|| panic!("{v}"))
}

/// Child processes: every IPC test binary re-runs itself with `AEROPLANT_TEST_ROLE` set and
/// `--exact child_entry`, so that the server (with this test-only plant) and the controllers
/// are real, separate processes.
pub mod procs {
    use std::path::PathBuf;
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};

    /// A unique iceoryx2 prefix and instance for one test.
    pub struct Scope {
        pub prefix: String,
        pub instance: String,
        pub dir: PathBuf,
    }

    impl Scope {
        /// A JSON report the test's processes wrote into its directory.
        pub fn report(&self, name: &str) -> serde_json::Value {
            let text = std::fs::read_to_string(self.dir.join(name))
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            serde_json::from_str(&text).unwrap()
        }

        pub fn new(test: &str) -> Self {
            let pid = std::process::id();
            let dir = std::env::temp_dir().join(format!("aeroplant-test-{test}-{pid}"));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Self {
                prefix: format!(
                    "apt{pid}{}_",
                    test.len() * 7 + test.bytes().map(|b| b as usize).sum::<usize>()
                ),
                instance: format!("{test}-{pid}"),
                dir,
            }
        }

        /// Starts this test binary's `child_entry` in `role` with `env`.
        pub fn spawn(&self, role: &str, env: &[(&str, String)]) -> Child {
            let exe = std::env::current_exe().unwrap();
            let mut c = Command::new(exe);
            c.args([
                "--exact",
                "child_entry",
                "--include-ignored",
                "--nocapture",
                "--test-threads",
                "1",
                "--quiet",
            ])
            .env("AEROPLANT_TEST_ROLE", role)
            .env("AEROPLANT_TEST_PREFIX", &self.prefix)
            .env("AEROPLANT_TEST_INSTANCE", &self.instance)
            .env("AEROPLANT_TEST_DIR", &self.dir)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
            for (k, v) in env {
                c.env(k, v);
            }
            c.spawn().unwrap()
        }
    }

    impl Drop for Scope {
        /// Removes this prefix's shared-memory and iceoryx2 files and the test directory.
        fn drop(&mut self) {
            for root in [
                "/dev/shm",
                "/tmp/iceoryx2",
                "/tmp/iceoryx2/services",
                "/tmp/iceoryx2/nodes",
            ] {
                if let Ok(rd) = std::fs::read_dir(root) {
                    for e in rd.flatten() {
                        if e.file_name().to_string_lossy().starts_with(&self.prefix) {
                            let p = e.path();
                            let _ = if p.is_dir() {
                                std::fs::remove_dir_all(&p)
                            } else {
                                std::fs::remove_file(&p)
                            };
                        }
                    }
                }
            }
            // Nodes killed with SIGKILL leave a folder named by node id holding prefixed tags.
            if let Ok(rd) = std::fs::read_dir("/tmp/iceoryx2/nodes") {
                for node in rd.flatten() {
                    let files: Vec<_> = std::fs::read_dir(node.path())
                        .map(|r| r.flatten().collect())
                        .unwrap_or_default();
                    let ours = !files.is_empty()
                        && files
                            .iter()
                            .all(|f| f.file_name().to_string_lossy().starts_with(&self.prefix));
                    if ours {
                        let _ = std::fs::remove_dir_all(node.path());
                    }
                }
            }
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }

    /// Output of a finished child.
    pub struct Done {
        pub code: Option<i32>,
        pub stdout: String,
        pub stderr: String,
    }

    /// What a controller that went silent and came back must show, locally or through the
    /// bridge: it saw its own silence flagged, then clean states after answering, and the
    /// server's report counts a silent event and inputs accepted from controller `id`.
    pub fn assert_silent_then_served(controller: &Done, report: &serde_json::Value, id: u32) {
        for key in ["saw_silent", "clean_after_answer"] {
            assert_eq!(
                value(&controller.stdout, key).as_deref(),
                Some("1"),
                "{key}: {}",
                controller.stdout
            );
        }
        let r = report;
        assert!(r["counters"]["silent_events"].as_u64().unwrap() >= 1, "{r}");
        assert_eq!(r["controllers"][0]["id"], id, "{r}");
        assert!(r["controllers"][0]["accepted"].as_u64().unwrap() > 0, "{r}");
    }

    /// Waits at most `secs` for the child; kills it and panics on timeout.
    pub fn wait(mut child: Child, secs: f64, what: &str) -> Done {
        let t0 = Instant::now();
        loop {
            if let Some(_status) = child.try_wait().unwrap() {
                let out = child.wait_with_output().unwrap();
                return Done {
                    code: out.status.code(),
                    stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
                    stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
                };
            }
            if t0.elapsed().as_secs_f64() > secs {
                let _ = child.kill();
                let out = child.wait_with_output().unwrap();
                panic!(
                    "{what} did not finish within {secs} s\nstdout:\n{}\nstderr:\n{}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILLs the child and reaps it (an unreaped child still counts as alive to iceoryx2).
    pub fn kill9(mut child: Child) {
        let _ = child.kill();
        let _ = child.wait();
    }

    /// A `key=value` line a child printed on stdout.
    pub fn value(out: &str, key: &str) -> Option<String> {
        out.lines().find_map(|l| {
            l.strip_prefix(&format!("{key}="))
                .map(|v| v.trim().to_string())
        })
    }
}

/// What the child processes do.
pub mod roles {
    use super::BendingPlant;
    use aeroplant::ipc::messages::{channels, flags};
    use aeroplant::ipc::{ControllerPorts, InputMsg, IpcOptions};
    use aeroplant::server::{serve_with_plant, ServeOptions};
    use iceoryx2::prelude::ZeroCopySend;
    use std::io::Write;
    use std::time::{Duration, Instant};

    fn env(k: &str) -> Option<String> {
        std::env::var(k).ok()
    }

    fn opts() -> IpcOptions {
        IpcOptions {
            instance: env("AEROPLANT_TEST_INSTANCE").unwrap(),
            prefix: env("AEROPLANT_TEST_PREFIX"),
        }
    }

    /// Entry point of a child; returns without doing anything when not a child.
    pub fn run() {
        let Some(role) = env("AEROPLANT_TEST_ROLE") else {
            return;
        };
        let code = match role.as_str() {
            "server" => server(),
            "controller" => controller(),
            "wrong-layout" => wrong_layout(),
            "watch" => watch(),
            other => {
                eprintln!("unknown role {other}");
                9
            }
        };
        std::io::stdout().flush().ok();
        std::process::exit(code);
    }

    fn server() -> i32 {
        let o = opts();
        let extra = env("AEROPLANT_TEST_SERVER_TOML").unwrap_or_default();
        let mut text = format!("[server]\ninstance = \"{}\"\n{extra}\n", o.instance);
        if let Some(v) = env("AEROPLANT_TEST_FLIGHT_V") {
            text.push_str(&format!(
                "[flight]\nairspeed_m_s = {v}\nair_density_kg_m3 = 1.225\nalpha_deg = 0.0\nsideslip_deg = 0.0\ngravity_m_s2 = 0.0\n"
            ));
        }
        let config = match aeroplant::config::from_str(&text, "test-server") {
            Ok(c) => c,
            Err(e) => {
                eprintln!("{e}");
                return 8;
            }
        };
        let mut plant = BendingPlant::new(0.01);
        let dir = std::path::PathBuf::from(env("AEROPLANT_TEST_DIR").unwrap());
        let name = env("AEROPLANT_TEST_REPORT").unwrap_or_else(|| "server.json".into());
        match serve_with_plant(
            &mut plant,
            &config,
            &ServeOptions {
                ipc_prefix: o.prefix,
                report_dir: None,
                report_json: Some(dir.join(name)),
                print_status: false,
                print_table: false,
                calibration: None,
            },
        ) {
            Ok(s) => match s.report.error {
                None => 0,
                Some(e) => {
                    eprintln!("server stopped: {e}");
                    2
                }
            },
            Err(e) => {
                eprintln!("server failed: {e:#}");
                1
            }
        }
    }

    /// Answers every state with δ = −0.5 q on the aileron and a constant 2 m/s gust; optionally a
    /// NaN at one step; optionally records every state's physics (as bits) to a file. With
    /// `AEROPLANT_TEST_LAYOUT` its inputs carry that layout version; with `AEROPLANT_TEST_HANG_AT`
    /// it stops answering after that many answers, writes `hung-<id>` into the test directory and
    /// sleeps (for the test to SIGKILL it). Prints how many states it saw again (`duplicates`).
    fn controller() -> i32 {
        let id: u32 = env("AEROPLANT_TEST_CONTROLLER_ID")
            .and_then(|v| v.parse().ok())
            .unwrap_or(1);
        let nan_at: Option<u64> = env("AEROPLANT_TEST_NAN_AT").and_then(|v| v.parse().ok());
        let run_s: f64 = env("AEROPLANT_TEST_RUN_S")
            .and_then(|v| v.parse().ok())
            .unwrap_or(30.0);
        let exit_after: Option<u64> = env("AEROPLANT_TEST_EXIT_AFTER").and_then(|v| v.parse().ok());
        let layout: Option<u32> = env("AEROPLANT_TEST_LAYOUT").and_then(|v| v.parse().ok());
        let hang_at: Option<u64> = env("AEROPLANT_TEST_HANG_AT").and_then(|v| v.parse().ok());
        let mut duplicates = 0u64;
        let mut last_step: Option<u64> = None;
        let mut record = env("AEROPLANT_TEST_RECORD").map(|f| {
            std::fs::File::create(std::path::Path::new(&env("AEROPLANT_TEST_DIR").unwrap()).join(f))
                .unwrap()
        });
        let ports = match ControllerPorts::connect(&opts(), id) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{e}");
                return 3;
            }
        };
        let t0 = Instant::now();
        let (mut answered, mut saw_silent, mut saw_rejected, mut clean_after_answer) =
            (0u64, false, false, false);
        let mut last_recorded = 0u64;
        let mut first_answer: Option<u64> = None;
        while t0.elapsed().as_secs_f64() < run_s {
            let s = match ports.wait_state(Duration::from_millis(100)) {
                Ok(Some(s)) => s,
                Ok(None) => continue,
                Err(e) => {
                    eprintln!("{e}");
                    return 4;
                }
            };
            let f = s.header.flags;
            saw_silent |= f & flags::CONTROLLER_SILENT != 0;
            saw_rejected |= f & flags::REJECTED_INPUT != 0;
            if let Some(fa) = first_answer {
                if s.header.step > fa + 20
                    && f & flags::CONTROLLER_SILENT == 0
                    && s.header.controllers_connected >= 1
                {
                    clean_after_answer = true;
                }
            }
            if let Some(r) = record.as_mut() {
                if s.header.step > last_recorded {
                    last_recorded = s.header.step;
                    let mut line = format!("{}", s.header.step);
                    for x in s
                        .tip_displacement_m
                        .iter()
                        .flatten()
                        .chain(s.node_displacement_m[..3].iter().flatten())
                        .chain(s.applied_control_rad.iter())
                    {
                        line.push_str(&format!(" {:016x}", x.to_bits()));
                    }
                    writeln!(r, "{line}").unwrap();
                }
            }
            if f & flags::SHUTTING_DOWN != 0 {
                break;
            }
            if last_step == Some(s.header.step) {
                duplicates += 1;
                continue;
            }
            last_step = Some(s.header.step);
            let mut i = InputMsg {
                step_answered: s.header.step,
                channels: channels::GUST | 0b01,
                gust_kind: 1,
                gust_amplitude_m_s: 2.0,
                ..Default::default()
            };
            i.control_deflection_rad[0] = (-0.5 * s.tip_displacement_m[0][2]).clamp(-0.35, 0.35);
            if nan_at == Some(s.header.step) {
                i.control_deflection_rad[0] = f64::NAN;
            }
            let sent = match layout {
                Some(v) => ports.send_raw(InputMsg {
                    layout_version: v,
                    controller_id: id,
                    send_time_ns: aeroplant::timing::clock::monotonic_now_ns(),
                    ..i
                }),
                None => ports.send(i),
            };
            if sent.is_err() {
                return 5;
            }
            first_answer.get_or_insert(s.header.step);
            answered += 1;
            if exit_after.is_some_and(|n| answered >= n) {
                break;
            }
            if hang_at.is_some_and(|n| answered >= n) {
                let dir = std::path::PathBuf::from(env("AEROPLANT_TEST_DIR").unwrap());
                std::fs::write(dir.join(format!("hung-{id}")), format!("{answered}")).unwrap();
                std::thread::sleep(Duration::from_secs(3600));
            }
        }
        println!("answered={answered}");
        println!("duplicates={duplicates}");
        println!("saw_silent={}", saw_silent as u8);
        println!("saw_rejected={}", saw_rejected as u8);
        println!("clean_after_answer={}", clean_after_answer as u8);
        0
    }

    /// Answers every state (as `controller`, id 9), watching the server's heartbeat
    /// (`ControllerPorts::server_liveness`) whenever a wait for a state times out. Once the
    /// heartbeat has been seen alive for `AEROPLANT_TEST_ALIVE_S` (default 1.5 s) with no new
    /// state, it writes `alive` into the test directory; when the server is gone it prints how
    /// long the heartbeat had stood still (`gone_silent_s`) and exits 0. Exit 6: never gone.
    fn watch() -> i32 {
        use aeroplant::ipc::Liveness;
        let alive_s: f64 = env("AEROPLANT_TEST_ALIVE_S")
            .and_then(|v| v.parse().ok())
            .unwrap_or(1.5);
        let ports = match ControllerPorts::connect(&opts(), 9) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{e}");
                return 3;
            }
        };
        let dir = std::path::PathBuf::from(env("AEROPLANT_TEST_DIR").unwrap());
        let t0 = Instant::now();
        let mut last_state = Instant::now();
        let (mut answered, mut marked) = (0u64, false);
        while t0.elapsed().as_secs_f64() < 60.0 {
            match ports.wait_state(Duration::from_millis(100)) {
                Ok(Some(s)) if s.header.flags & flags::SHUTTING_DOWN == 0 => {
                    last_state = Instant::now();
                    let i = InputMsg {
                        step_answered: s.header.step,
                        ..Default::default()
                    };
                    if ports.send(i).is_err() {
                        return 5;
                    }
                    answered += 1;
                }
                Ok(_) => {}
                Err(e) => {
                    eprintln!("{e}");
                    return 4;
                }
            }
            match ports.server_liveness() {
                Ok(Liveness::Alive) => {
                    if !marked && last_state.elapsed().as_secs_f64() > alive_s {
                        std::fs::write(dir.join("alive"), "1").unwrap();
                        marked = true;
                    }
                }
                Ok(Liveness::NotSeen) => {}
                Ok(Liveness::Gone { silent_s }) => {
                    println!("answered={answered}");
                    println!("alive_marked={}", marked as u8);
                    println!("gone_silent_s={silent_s}");
                    return 0;
                }
                Err(e) => {
                    eprintln!("{e}");
                    return 4;
                }
            }
        }
        println!("answered={answered}");
        6
    }

    /// The input message as an older build might have had it: same type name, other layout.
    #[repr(C)]
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("aeroplant::Input::v1")]
    struct OldInput {
        controller_id: u32,
        deflection_rad: [f32; 4],
    }

    fn wrong_layout() -> i32 {
        let o = opts();
        let node = aeroplant::ipc::services::create_node(&o, "old-controller").unwrap();
        let names = aeroplant::ipc::ServiceNames::new(&o.instance);
        match aeroplant::ipc::services::open_pubsub::<OldInput>(
            &node,
            &names.input,
            &aeroplant::ipc::services::INPUT_SETTINGS,
        ) {
            Ok(_) => {
                println!("opened=1");
                0
            }
            Err(e) => {
                eprintln!("{e}");
                3
            }
        }
    }
}
