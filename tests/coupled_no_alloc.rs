//! The coupled step allocates nothing after start-up (issue 4; the real-time rule of the
//! project): a counting global allocator around 20 steps of a plunging, gust-loaded wing with
//! control inputs, loosely and strongly coupled. Its own test binary, so no other test allocates
//! meanwhile.

use aeroplant::config;
use aeroplant::plant_io::{GustCommand, GustKind, Plant, PlantInputs, PlantOutputs};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_coupled_step_allocates_nothing() {
    for extra in [None, Some("coupling.sub_iterations=2")] {
        let mut o: Vec<String> = [
            "aero.surfaces.0.chordwise_panels=4",
            "aero.surfaces.0.spanwise_panels=8",
            "aero.wake_rows=20",
            "structure.members.0.elements=8",
            "structure.members.1.elements=8",
            "coupling.motion.kind=\"plunge\"",
            "coupling.motion.frequency_rad_s=5.0",
            "coupling.motion.plunge_amplitude_m=0.3",
        ]
        .map(String::from)
        .to_vec();
        o.extend(extra.map(String::from));
        let cfg = config::load_with_overrides(Path::new("config/hale-wing.toml"), &o).unwrap();
        let mut plant = aeroplant::coupling::plant::build(&cfg).unwrap();
        let mut inputs = PlantInputs {
            gust: GustCommand {
                kind: GustKind::OneMinusCosine,
                amplitude_m_s: 1.0,
                length_m: 10.0,
                front_x_m: -5.0,
            },
            ..PlantInputs::default()
        };
        let mut out = PlantOutputs::default();
        // Past the wake's growth to its full length (20 rows).
        for _ in 0..25 {
            plant.step(&inputs, &mut out).unwrap();
        }
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        for k in 0..20 {
            inputs.control_deflection_rad[0] = 0.01 * k as f64;
            plant.step(&inputs, &mut out).unwrap();
        }
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(after - before, 0, "allocations in 20 steps ({extra:?})");
    }
}
