//! The impulsive start through the command line, `coupling.simulate.start = "impulsive"`: the
//! wing set moving at full speed at t = 0 with no wake (Wagner's sudden-start problem,
//! docs/verification.md "Wagner's function"), on the shipped AR 8 wing stretched to aspect
//! ratio 400 so that it is two-dimensional to within its own steady lift, 16 chordwise panels
//! and dt = one panel chord / V (as `tests/uvlm_unsteady.rs`, `sudden_start_follows_wagner`).

use std::process::Command;

const CONFIG: &str = "config/rect-wing-ar8.toml";
/// Semichord b, m, and speed V, m/s, of `config/rect-wing-ar8.toml`.
const SEMICHORD_M: f64 = 0.5;
const SPEED_M_S: f64 = 10.0;
const CHORDWISE: usize = 16;
/// s = V t / b of the last step checked.
const S_LAST: f64 = 20.0;

/// The overrides that make the shipped wing a high-aspect-ratio strip with a long frozen wake.
const HIGH_AR: [&str; 4] = [
    "aero.surfaces.0.stations.1.leading_edge_m=[0.0, 200.0, 0.0]",
    "aero.surfaces.0.chordwise_panels=16",
    "aero.surfaces.0.spanwise_panels=4",
    "aero.wake_rows=200",
];

fn run(args: &[&str], sets: &[&str]) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_aeroplant"));
    cmd.args(args);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.output().expect("aeroplant runs")
}

/// `simulate --csv` of the given starts and steps: the wing's CL per step (row k is step k + 1).
fn wing_cl(steps: usize, sets: &[&str], tag: &str) -> Vec<f64> {
    let dir = std::env::temp_dir().join(format!("aeroplant-impulsive-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join(format!("{tag}.csv"));
    let steps_s = steps.to_string();
    let out = run(
        &[
            "simulate",
            CONFIG,
            "--steps",
            &steps_s,
            "--csv",
            csv.to_str().unwrap(),
        ],
        sets,
    );
    assert!(
        out.status.success(),
        "simulate {sets:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    std::fs::remove_file(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "wing_cl")
        .expect("wing_cl");
    lines
        .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
        .collect()
}

/// The lift after a sudden start is well below the steady lift and rises toward it along
/// Wagner's function. Step 1 (s = 0) carries the non-circulatory impulse of the start (ρ ∂Γ/∂t
/// with Γ jumping from zero within one dt), so the circulatory lift is read from step 2 on:
/// about half the steady lift there (φ(0) = 0.5), then φ = 0.669, 0.758, 0.875, 0.937 at
/// s = 2, 4, 10, 20 within 3 % (measured 2.1, 1.2, 0.7, 0.5 %), rising at every step from the
/// third on (step 2 still holds a little of the impulse). The static start of the same wing (the
/// default) starts at the steady lift instead.
#[test]
fn impulsive_start_follows_wagner_from_the_cli() {
    let dt_s = 1.0 / CHORDWISE as f64 / SPEED_M_S;
    // Step n is at t = (n − 1) dt: the first step is the start.
    let step_at = |s: f64| (s * SEMICHORD_M / SPEED_M_S / dt_s).round() as usize + 1;
    let last = step_at(S_LAST);
    let mut sets = HIGH_AR.to_vec();
    sets.push("aero.wake_horseshoe=false");
    let steady = wing_cl(1, &HIGH_AR, "static")[0];
    let mut impulsive_sets = sets.clone();
    impulsive_sets.push("coupling.simulate.start=impulsive");
    let cl = wing_cl(last, &impulsive_sets, "impulsive");
    let phi = |n: usize| cl[n - 1] / steady;
    assert!(steady > 0.2, "steady CL {steady} at 2 deg");
    assert!(
        (0.45..0.62).contains(&phi(2)),
        "step 2: L/L_steady = {} (about half)",
        phi(2)
    );
    for n in 4..=last {
        assert!(
            phi(n) > phi(n - 1),
            "step {n}: {} after {}",
            phi(n),
            phi(n - 1)
        );
    }
    for (s, wagner) in [(2.0, 0.669), (4.0, 0.758), (10.0, 0.875), (20.0, 0.937)] {
        let l = phi(step_at(s));
        println!("s = {s}: L/L_steady = {l:.4}, Wagner {wagner}");
        assert!((l / wagner - 1.0).abs() < 0.03, "s = {s}: {l} vs {wagner}");
    }
    // The static start (no structure here: the steady solution) has no transient.
    let from_static = wing_cl(3, &sets, "static-no-horseshoe");
    assert!(
        (from_static[0] / steady - 1.0).abs() < 0.05,
        "{from_static:?}"
    );
}

/// The keys that cannot make an impulsive start are refused by name: an unknown start, a
/// `start_from_static` that says otherwise, and a horseshoe-ended wake (its legs would carry the
/// starting vortex to infinity).
#[test]
fn bad_starts_are_refused_by_key() {
    let refused = |sets: &[&str], expect: &[&str]| {
        let out = run(&["simulate", CONFIG, "--steps", "1"], sets);
        assert!(!out.status.success(), "{sets:?} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        for e in expect {
            assert!(err.contains(e), "{sets:?}: `{e}` not in {err}");
        }
    };
    refused(
        &["coupling.simulate.start=sudden"],
        &["coupling.simulate.start", "sudden", "impulsive"],
    );
    refused(
        &[
            "coupling.simulate.start=impulsive",
            "coupling.simulate.start_from_static=true",
        ],
        &["coupling.simulate.start", "start_from_static"],
    );
    refused(
        &["coupling.simulate.start=impulsive"],
        &["coupling.simulate.start", "aero.wake_horseshoe"],
    );
}
