#[test]
fn scratch() {
    for v in [150.0, 170.0] {
        let cfg = aeroplant::config::load_with_overrides(std::path::Path::new("config/goland.toml"), &[format!("flight.airspeed_m_s={v}"), "coupling.flutter.duration_s=2.0".into()]).unwrap();
        let (h, dt) = aeroplant::coupling::analysis::flutter_response(&cfg).unwrap();
        let s: String = h.iter().enumerate().map(|(i, x)| format!("{} {}\n", i as f64 * dt, x)).collect();
        std::fs::write(format!("/tmp/scratch/g{v}.txt"), s).unwrap();
    }
}
