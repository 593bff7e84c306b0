#!/usr/bin/env python3
"""SHARPy's UVLM time step on the cases of `benches/uvlm_step.rs`, to make the speed-up on the machine at hand.

What it runs: SHARPy 2.4 (PyPI package `ic-sharpy`), aerodynamics only, on the benchmark wing of
`config/rect-wing-ar8.toml`: a rectangular flat plate, chord 1 m, span 8 m (aspect ratio 8), one lifting surface
of 8 chordwise x 32 spanwise uniform panels (the config's 16 per half-span, mirrored), free stream 10 m/s at
2 deg angle of attack, density 1.225 kg/m^3, dt = panel chord / speed = 0.0125 s, a wake of 40, 80 and 160 rows
kept full (SHARPy's wake is a fixed number of rows: each step sheds one and drops the oldest), frozen wake
(`StepUvlm` convection scheme 2: convected with the background flow) and free wake (scheme 3: force-free roll-up).
The structure is a rigid, clamped beam that is never solved (`DynamicUVLM`, SHARPy's aerodynamics-only time
marching), so every step is one UVLM step.

Each case is set up the way SHARPy cases are: `.fem.h5`, `.aero.h5` and `.sharpy` files written by this script
into a temporary directory (removed at the end), run by `sharpy.sharpy_main.main` with the solver flow
BeamLoader, AerogridLoader (straight wake along the free stream), StaticUvlm (the steady start, as the Rust
bench's `solve_steady`), DynamicUVLM with StepUvlm.

Timed: only `StepUvlm.run`, the UVLM step itself (the free-stream velocities from the generator, then in
SHARPy's C++ library the induced velocities, the linear solve, the forces and the wake convection), wrapped from
this script without editing SHARPy. The grid
update and the copy of the time-step record that DynamicUVLM does around it are left out of the step time and
shown separately as the whole loop's time per step.

Protocol (the Rust bench's, after a short warm-up): after `--warmup` untimed steps (default 2), three runs of `--steps` steps (default
100) follow each other; the figure is the mean step time of the best of the three runs (wall clock), with the
p50 / max of all timed steps and the process CPU time per step of the best run (what to read on a machine shared
with other jobs).

Threads: `--threads N` (default 1) sets OMP_NUM_THREADS (SHARPy's UVLM library is OpenMP), the BLAS thread
variables and SHARPy's own `num_cores` settings before SHARPy is loaded; run the script once per thread count.

Run:
    pip install ic-sharpy==2.4
    python3 benches/sharpy_uvlm_step.py [--threads N] [--rows 40,80,160] [--steps 100] [--wake frozen,free]
The wheel's beam library (`xbeam/libxbeam.so`, loaded by SHARPy even for aerodynamics only) links to the system's
LAPACK and gfortran runtime: on Debian or Ubuntu `apt-get install liblapack3 libgfortran5` if SHARPy's import
fails on them. SHARPy also imports Mayavi's `tvtk` for its VTK writers, which the package does not install and
this bench does not use: without it, the script stands in a placeholder that fails only if called.
The free wake at 160 rows takes a few seconds a step on a small machine: `--wake free --steps 30` keeps it to
minutes (say so beside the figures).

Differences from the Rust case: SHARPy's Biot-Savart kernel has no vortex core (it cuts off within
`vortex_radius`, 1e-6 m by default) where the config uses the offset core with a 0.01 m wake core radius, and
its frozen wake is convected with the free stream only (the same for a wing at rest).
"""

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time

# The benchmark wing (config/rect-wing-ar8.toml).
CHORD_M = 1.0
SPAN_M = 8.0
CHORDWISE_PANELS = 8
SPANWISE_PANELS = 32  # 16 per half-span, mirrored
AIRSPEED_M_S = 10.0
DENSITY_KG_M3 = 1.225
ALPHA_DEG = 2.0
DT_S = CHORD_M / CHORDWISE_PANELS / AIRSPEED_M_S

CONVECTION_SCHEME = {"frozen": 2, "free": 3}


def cpu_model():
    """The CPU's model name from /proc/cpuinfo (or what Python knows elsewhere)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=1, help="OpenMP / BLAS threads and SHARPy num_cores (default 1)")
    p.add_argument("--rows", default="40,80,160", help="wake rows, comma separated (default 40,80,160)")
    p.add_argument("--steps", type=int, default=100, help="steps per timed run (default 100)")
    p.add_argument("--runs", type=int, default=3, help="timed runs per case, the best is reported (default 3)")
    p.add_argument("--warmup", type=int, default=2, help="untimed steps before the runs (default 2)")
    p.add_argument("--wake", default="frozen,free", help="wake models, comma separated: frozen, free")
    a = p.parse_args()
    a.rows = [int(r) for r in a.rows.split(",") if r.strip()]
    a.wake = [w.strip() for w in a.wake.split(",") if w.strip()]
    for w in a.wake:
        if w not in CONVECTION_SCHEME:
            p.error(f"unknown wake model {w!r}: use frozen and/or free")
    if a.threads < 1 or a.steps < 1 or a.runs < 1 or a.warmup < 0 or not a.rows or min(a.rows) < 1:
        p.error("threads, steps, runs and rows must be positive, warmup non-negative")
    return a


def set_threads(n):
    """Thread counts of the OpenMP runtime and the BLAS libraries; must run before they are loaded."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
        os.environ[var] = str(n)
    os.environ.setdefault("OMP_DYNAMIC", "FALSE")
    # jax is imported by SHARPy but not used here: keep it on the CPU and quiet.
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")


def stub_tvtk():
    """SHARPy 2.4 imports `tvtk` (Mayavi's VTK wrapper) at load time for its VTK writers and modal output, which
    this bench never uses, and the PyPI package does not pull it in: when it is absent, stand in a module that
    fails only if something calls it."""
    try:
        import tvtk.api  # noqa: F401
        return
    except ImportError:
        pass
    import types

    class Unavailable:
        def __getattr__(self, attr):
            raise RuntimeError("tvtk (Mayavi) is not installed: SHARPy's VTK output is unavailable")

        def __call__(self, *a, **k):
            self.__getattr__("__call__")

    package = types.ModuleType("tvtk")
    api = types.ModuleType("tvtk.api")
    api.tvtk = Unavailable()
    api.write_data = Unavailable()
    package.api = api
    sys.modules["tvtk"] = package
    sys.modules["tvtk.api"] = api


def write_case(route, name):
    """The wing's `.fem.h5` (a rigid straight beam along the leading edge) and `.aero.h5` (a flat plate)."""
    import h5py
    import numpy as np

    n_elem = SPANWISE_PANELS // 2  # three-node elements: two spanwise panels each
    n_node = 2 * n_elem + 1
    y = np.linspace(-0.5 * SPAN_M, 0.5 * SPAN_M, n_node)
    coordinates = np.zeros((n_node, 3))
    coordinates[:, 1] = y
    # Element nodes: the two ends, then the middle one.
    connectivities = np.array([[2 * e, 2 * e + 2, 2 * e + 1] for e in range(n_elem)], dtype=int)
    # The wing never deforms: stiff, light, and the structure is not solved anyway.
    stiffness_db = np.diag([1e9, 1e9, 1e9, 1e8, 1e8, 1e8])[None, :, :]
    mass_db = np.diag([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])[None, :, :]
    # Beam along +y: the local y axis of every node points to -x (so the chord runs to +x from the beam).
    for_delta = np.zeros((n_elem, 3, 3))
    for_delta[:, :, 0] = -1.0
    boundary_conditions = np.zeros(n_node, dtype=int)
    boundary_conditions[0] = 1  # clamped
    boundary_conditions[-1] = -1  # free end
    with h5py.File(os.path.join(route, name + ".fem.h5"), "w") as f:
        f["coordinates"] = coordinates
        f["connectivities"] = connectivities
        f["num_node_elem"] = 3
        f["num_node"] = n_node
        f["num_elem"] = n_elem
        f["stiffness_db"] = stiffness_db
        f["elem_stiffness"] = np.zeros(n_elem, dtype=int)
        f["mass_db"] = mass_db
        f["elem_mass"] = np.zeros(n_elem, dtype=int)
        f["frame_of_reference_delta"] = for_delta
        f["structural_twist"] = np.zeros((n_elem, 3))
        f["boundary_conditions"] = boundary_conditions
        f["beam_number"] = np.zeros(n_elem, dtype=int)
        f["body_number"] = np.zeros(n_elem, dtype=int)
        f["app_forces"] = np.zeros((n_node, 6))

    camber = np.column_stack([np.linspace(0.0, 1.0, 11), np.zeros(11)])  # flat plate
    with h5py.File(os.path.join(route, name + ".aero.h5"), "w") as f:
        f["aero_node"] = np.ones(n_node, dtype=bool)
        f["chord"] = np.full((n_elem, 3), CHORD_M)
        f["twist"] = np.zeros((n_elem, 3))
        f["sweep"] = np.zeros((n_elem, 3))
        f["elastic_axis"] = np.zeros((n_elem, 3))  # the beam is the leading edge, as the config's stations
        f["airfoil_distribution"] = np.zeros((n_elem, 3), dtype=int)
        f["surface_distribution"] = np.zeros(n_elem, dtype=int)
        f["surface_m"] = np.array([CHORDWISE_PANELS], dtype=int)
        f["m_distribution"] = "uniform".encode("ascii")
        f["first_twist"] = np.array(True)
        f.create_group("airfoils")["0"] = camber


def settings(route, name, rows, convection, n_steps, threads):
    """SHARPy's settings for one case, as the case's .sharpy file holds them."""
    import numpy as np

    a = np.deg2rad(ALPHA_DEG)
    u_dir = [float(np.cos(a)), 0.0, float(np.sin(a))]
    velocity = {"u_inf": AIRSPEED_M_S, "u_inf_direction": u_dir}
    step_uvlm = {
        "print_info": False,
        "num_cores": threads,
        "n_time_steps": n_steps,
        "convection_scheme": CONVECTION_SCHEME[convection],
        "dt": DT_S,
        "velocity_field_generator": "SteadyVelocityField",
        "velocity_field_input": velocity,
        "rho": DENSITY_KG_M3,
        "cfl1": True,
        "gamma_dot_filtering": 0,
    }
    return {
        "SHARPy": {
            "case": name,
            "route": route,
            "flow": ["BeamLoader", "AerogridLoader", "StaticUvlm", "DynamicUVLM"],
            "write_screen": False,
            "write_log": False,
            "log_folder": os.path.join(route, "output"),
        },
        "BeamLoader": {"unsteady": False, "orientation": [1.0, 0.0, 0.0, 0.0]},
        "AerogridLoader": {
            "unsteady": True,
            "aligned_grid": True,
            # The chords along x (with the free stream's direction here, `aligned_grid` would turn the strips
            # about z by the angle of attack); the angle of attack is in the free stream and the wake.
            "freestream_dir": [1.0, 0.0, 0.0],
            "mstar": rows,
            "wake_shape_generator": "StraightWake",
            "wake_shape_generator_input": {"u_inf": AIRSPEED_M_S, "u_inf_direction": u_dir, "dt": DT_S},
        },
        "StaticUvlm": {
            "print_info": False,
            "horseshoe": False,
            "num_cores": threads,
            "n_rollup": 0,
            "velocity_field_generator": "SteadyVelocityField",
            "velocity_field_input": velocity,
            "rho": DENSITY_KG_M3,
        },
        "DynamicUVLM": {
            "print_info": False,
            "structural_solver": "NoStructural",  # required by the settings, never called
            "structural_solver_settings": {},
            "aero_solver": "StepUvlm",
            "aero_solver_settings": step_uvlm,
            "n_time_steps": n_steps,
            "dt": DT_S,
            "include_unsteady_force_contribution": False,
            "postprocessors": [],
            "postprocessors_settings": {},
        },
    }


def run_case(rows, convection, args):
    """Runs one case; returns the step times (wall, s), CPU times (s) and the loop's wall time per step."""
    import configobj
    import sharpy.sharpy_main
    import sharpy.solvers.dynamicuvlm as dynamicuvlm
    import sharpy.solvers.stepuvlm as stepuvlm

    n_steps = args.warmup + args.runs * args.steps
    wall, cpu, loop = [], [], []
    original_step = stepuvlm.StepUvlm.run
    original_loop = dynamicuvlm.DynamicUVLM.run

    def timed_step(self, **kwargs):
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = original_step(self, **kwargs)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        return out

    def timed_loop(self, **kwargs):
        t0 = time.perf_counter()
        out = original_loop(self, **kwargs)
        loop.append(time.perf_counter() - t0)
        return out

    route = tempfile.mkdtemp(prefix="sharpy_uvlm_step_")
    name = f"rect_ar8_{convection}_{rows}"
    try:
        write_case(route, name)
        stepuvlm.StepUvlm.run = timed_step
        dynamicuvlm.DynamicUVLM.run = timed_loop
        case_file = os.path.join(route, name + ".sharpy")
        config = configobj.ConfigObj(settings(route, name, rows, convection, n_steps, args.threads))
        config.filename = case_file
        config.write()
        data = sharpy.sharpy_main.main(["sharpy", case_file])
    finally:
        stepuvlm.StepUvlm.run = original_step
        dynamicuvlm.DynamicUVLM.run = original_loop
        shutil.rmtree(route, ignore_errors=True)
    if len(wall) != n_steps:
        raise RuntimeError(f"{len(wall)} StepUvlm steps timed, {n_steps} expected")
    tstep = data.aero.timestep_info[-1]
    m, n = tstep.dimensions[0]
    m_star, n_star = tstep.dimensions_star[0]
    if (m, n, m_star) != (CHORDWISE_PANELS, SPANWISE_PANELS, rows):
        raise RuntimeError(f"lattice {m} x {n} with {m_star} wake rows, expected "
                           f"{CHORDWISE_PANELS} x {SPANWISE_PANELS} with {rows}")
    lift = float(sum(f[2].sum() for f in tstep.forces))  # steady forces on the lattice's nodes, N (z)
    return wall[args.warmup:], cpu[args.warmup:], loop[0] / n_steps, lift


def percentile(sorted_xs, q):
    i = min(len(sorted_xs) - 1, max(0, int(round(q * (len(sorted_xs) - 1)))))
    return sorted_xs[i]


def main():
    args = parse_args()
    set_threads(args.threads)
    stub_tvtk()
    try:
        import sharpy.version
        import numpy  # noqa: F401  (loaded after the thread variables are set)
    except ImportError as e:
        sys.exit(f"SHARPy is not installed ({e}): pip install ic-sharpy==2.4")
    version = getattr(sharpy.version, "__version__", "?")
    print(f"CPU: {cpu_model()} ({os.cpu_count()} logical CPUs)")
    print(f"SHARPy {version}, Python {platform.python_version()}, {args.threads} thread"
          f"{'' if args.threads == 1 else 's'} (OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}, num_cores)")
    print(f"wing {CHORDWISE_PANELS} x {SPANWISE_PANELS} panels, chord {CHORD_M} m, span {SPAN_M} m, "
          f"V {AIRSPEED_M_S} m/s, alpha {ALPHA_DEG} deg, rho {DENSITY_KG_M3}, dt {DT_S} s; "
          f"{args.warmup} warm-up steps, best of {args.runs} runs of {args.steps} steps")
    print()
    header = (f"{'case':<17}{'step best-of-' + str(args.runs):>18}{'p50':>10}{'max':>10}"
              f"{'CPU/step':>12}{'loop/step':>12}{'lift':>10}")
    print(header)
    print(f"{'':<17}{'(StepUvlm.run)':>18}{'ms':>10}{'ms':>10}{'ms':>12}{'ms':>12}{'N':>10}")
    results = []
    for convection in args.wake:
        for rows in args.rows:
            wall, cpu, loop, lift = run_case(rows, convection, args)
            best, best_cpu = float("inf"), float("inf")
            for r in range(args.runs):
                chunk = slice(r * args.steps, (r + 1) * args.steps)
                best = min(best, sum(wall[chunk]) / args.steps)
                best_cpu = min(best_cpu, sum(cpu[chunk]) / args.steps)
            s = sorted(wall)
            print(f"{convection:<7}{rows:>4} rows  {best * 1e3:>14.2f} ms{percentile(s, 0.5) * 1e3:>10.2f}"
                  f"{s[-1] * 1e3:>10.2f}{best_cpu * 1e3:>12.2f}{loop * 1e3:>12.2f}{lift:>10.2f}", flush=True)
            results.append((convection, rows, best * 1e3, best_cpu * 1e3))
    print()
    print("step: mean StepUvlm.run wall time of the best run; CPU/step: process CPU time of the best run "
          "(includes every thread); loop/step: DynamicUVLM's whole loop (grid update, step, record copy) "
          "including the warm-up, per step; lift: sum of the z forces on the lattice at the last step.")
    print("On a machine shared with other jobs the wall time includes waiting for a core: compare CPU/step "
          "with the CPU/step column of `cargo bench --bench uvlm_step` (its speed-up is computed on it).")
    print(f"SHARPy reference for benches/uvlm_step.rs on this CPU ({cpu_model()}, {args.threads} thread"
          f"{'' if args.threads == 1 else 's'}, best of {args.runs} x {args.steps} steps):")
    for convection in args.wake:
        case = [(r, w, c) for k, r, w, c in results if k == convection]
        print(f"  {convection} wake, {' / '.join(str(r) for r, _, _ in case)} rows: "
              f"wall {' / '.join(f'{w:.1f}' for _, w, _ in case)} ms, "
              f"CPU {' / '.join(f'{c:.1f}' for _, _, c in case)} ms a step")


if __name__ == "__main__":
    main()
