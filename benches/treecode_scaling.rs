//! One evaluation of all wake-on-wake velocities against wake size, direct sum against treecode,
//! to show how the treecode's cost grows with N (N log N expected) against the direct sum's N².
//!
//! Run: `cargo bench --bench treecode_scaling`. The wake is
//! `aero::treecode::SyntheticWake` (32 spanwise rings, rows of 0.125 m behind an 8 m span, rolled
//! up), packed into unique segments (about 2 per ring); the targets are its corner points. The
//! treecode time includes `build` (tree and moments) and `velocities` at the default θ, leaf size
//! and mixed-precision setting. The direct sum (SIMD f64 kernel, one thread) is measured up to
//! 20,000 rings and extrapolated above as `c N_s N_t` with `c` from the largest measured size
//! (marked "extrapolated"). The growth exponent is the least-squares slope of ln t against ln N
//! over all treecode sizes; for N log N over 1e3–1e5 that slope is about 1.1 (d ln(N ln N) /
//! d ln N = 1 + 1/ln N), for N² it would be 2.

use aeroplant::aero::simd::{add_velocities, VelocitySlicesMut};
use aeroplant::aero::treecode::{
    SyntheticWake, Treecode, TreecodeStats, DEFAULT_F32_THETA, DEFAULT_LEAF_SIZE, DEFAULT_THETA,
};
use aeroplant::parallel::{Par, Scoped};
use std::time::Instant;

const CORE_M: f64 = 0.025;
const DIRECT_MAX_RINGS: usize = 20_000;

struct Out {
    u: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
}
impl Out {
    fn new(n: usize) -> Self {
        Self {
            u: vec![0.0; n],
            v: vec![0.0; n],
            w: vec![0.0; n],
        }
    }
    fn view(&mut self) -> VelocitySlicesMut<'_> {
        VelocitySlicesMut {
            u: &mut self.u,
            v: &mut self.v,
            w: &mut self.w,
        }
    }
    fn error_vs(&self, r: &Out) -> f64 {
        let mut md: f64 = 0.0;
        let mut mv: f64 = 0.0;
        for i in 0..self.u.len() {
            md = md.max(
                ((self.u[i] - r.u[i]).powi(2)
                    + (self.v[i] - r.v[i]).powi(2)
                    + (self.w[i] - r.w[i]).powi(2))
                .sqrt(),
            );
            mv = mv.max((r.u[i].powi(2) + r.v[i].powi(2) + r.w[i].powi(2)).sqrt());
        }
        md / mv
    }
}

fn best_of<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        f();
        best = best.min(t0.elapsed().as_secs_f64());
    }
    best
}

fn tree_time(
    tc: &mut Treecode,
    wake: &SyntheticWake,
    segs: &aeroplant::aero::treecode::SegmentBuffer,
    theta: f64,
    threads: usize,
    reps: usize,
    out: &mut Out,
) -> f64 {
    tree_time_stats(tc, wake, segs, theta, threads, reps, out).0
}

fn tree_time_stats(
    tc: &mut Treecode,
    wake: &SyntheticWake,
    segs: &aeroplant::aero::treecode::SegmentBuffer,
    theta: f64,
    threads: usize,
    reps: usize,
    out: &mut Out,
) -> (f64, TreecodeStats) {
    let mut stats = TreecodeStats::default();
    let t = best_of(reps, || {
        tc.build(&segs.as_slices()).expect("build");
        stats = tc
            .velocities_par(
                &wake.corners(),
                theta,
                CORE_M,
                &mut out.view(),
                Par::team(&mut Scoped::new(threads)),
            )
            .expect("velocities");
    });
    (t, stats)
}

/// Least-squares slope of y against x.
fn slope(points: &[(f64, f64)]) -> f64 {
    let m = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / m, sy / m);
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.0 - mx).powi(2))
    });
    sxy / sxx
}

fn main() {
    println!("{}", aeroplant::timing::CpuInfo::read());
    let arch = pulp::Arch::new();
    println!(
        "theta {DEFAULT_THETA}, leaf {DEFAULT_LEAF_SIZE}, f32 near-field theta {DEFAULT_F32_THETA}, core {CORE_M} m"
    );

    // Part 1: the UVLM benchmark's wake (32 x 160 rings): error and time against theta.
    let wake = SyntheticWake::rolled_up(160, 32, 8.0, 0.125);
    let segs = wake.segments();
    let n_t = wake.x.len();
    let mut reference = Out::new(n_t);
    let t_direct = best_of(2, || {
        reference.view().fill_zero();
        add_velocities(
            arch,
            &segs.as_slices(),
            &wake.corners(),
            CORE_M,
            &mut reference.view(),
        );
    });
    println!(
        "\n32 x 160 rings ({} segments, {n_t} targets): direct {:.2} ms",
        segs.len(),
        t_direct * 1e3
    );
    println!("| theta | max error / max abs v | treecode 1 thread ms | 2 threads ms |");
    println!("| --- | --- | --- | --- |");
    let mut tc = Treecode::with_capacities(segs.len(), n_t, DEFAULT_LEAF_SIZE);
    let mut out = Out::new(n_t);
    for theta in [0.5, 0.4, 0.3, 0.25, 0.2] {
        let t1 = tree_time(&mut tc, &wake, &segs, theta, 1, 5, &mut out);
        let err = out.error_vs(&reference);
        let t2 = tree_time(&mut tc, &wake, &segs, theta, 2, 5, &mut out);
        println!(
            "| {theta} | {err:.2e} | {:.2} | {:.2} |",
            t1 * 1e3,
            t2 * 1e3
        );
    }

    // Part 2: scaling with wake size.
    println!("\n| rings | segments | targets | direct s | treecode s (1 thr) | treecode s (2 thr) | speed-up (1 thr) | error | treecode ns / (N log2 N) | interactions / (N log2 N) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut fit: Vec<(f64, f64)> = Vec::new();
    let mut fit_work: Vec<(f64, f64)> = Vec::new();
    let mut c_direct = 0.0;
    for rings in [1_000, 2_000, 5_000, 10_000, 20_000, 50_000, 100_000] {
        let rows = rings / 32;
        let wake = SyntheticWake::rolled_up(rows, 32, 8.0, 0.125);
        let segs = wake.segments();
        let n_t = wake.x.len();
        let n_rings = rows * 32;
        let reps = if n_rings <= 10_000 { 5 } else { 2 };
        let mut tc = Treecode::with_capacities(segs.len(), n_t, DEFAULT_LEAF_SIZE);
        let mut out = Out::new(n_t);
        let (t_tree, stats) =
            tree_time_stats(&mut tc, &wake, &segs, DEFAULT_THETA, 1, reps, &mut out);
        // Interactions: direct pairs (f64 and f32) plus expansion evaluations, each counted once.
        let work = (stats.near_pairs + stats.near_pairs_f32 + stats.far_evaluations) as f64;
        let mut out2 = Out::new(n_t);
        let t_tree2 = tree_time(&mut tc, &wake, &segs, DEFAULT_THETA, 2, reps, &mut out2);
        let (direct_s, direct_note, err) = if n_rings <= DIRECT_MAX_RINGS {
            let mut r = Out::new(n_t);
            let t = best_of(1, || {
                r.view().fill_zero();
                add_velocities(
                    arch,
                    &segs.as_slices(),
                    &wake.corners(),
                    CORE_M,
                    &mut r.view(),
                );
            });
            c_direct = t / (segs.len() as f64 * n_t as f64);
            (t, "", format!("{:.2e}", out.error_vs(&r)))
        } else {
            (
                c_direct * segs.len() as f64 * n_t as f64,
                " (extrapolated)",
                "n/a".to_string(),
            )
        };
        let n = n_rings as f64;
        fit.push((n.ln(), t_tree.ln()));
        fit_work.push((n.ln(), work.ln()));
        println!(
            "| {n_rings} | {} | {n_t} | {direct_s:.3}{direct_note} | {t_tree:.4} | {t_tree2:.4} | {:.0} | {err} | {:.1} | {:.1} |",
            segs.len(),
            direct_s / t_tree,
            t_tree * 1e9 / (n * n.log2()),
            work / (n * n.log2())
        );
    }
    let nlogn_slope = 1.0 + 1.0 / (1e3f64.sqrt() * 1e5f64.sqrt()).ln();
    println!(
        "\nfitted growth exponent: treecode time {:.2}, treecode interaction count {:.2} (N log N over this range: {nlogn_slope:.2}; direct: 2)",
        slope(&fit),
        slope(&fit_work)
    );
    println!("(times are wall-clock on a shared 2-core machine: read the interaction-count exponent as the load-independent one)");
}
