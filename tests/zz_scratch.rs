use aeroplant::coupling::plant::CoupledPlant;
#[test]
fn scratch() {
    for (el, sp) in [(16, 32), (16,16)] {
    let cfg = aeroplant::config::load_with_overrides(std::path::Path::new("config/hale-wing.toml"), &["flight.gravity_m_s2=0".into(), format!("structure.members.0.elements={el}"), format!("structure.members.1.elements={el}"), format!("aero.surfaces.0.spanwise_panels={sp}"), "coupling.static_max_iterations=2".into()]).unwrap();
    let mut p = CoupledPlant::new(&cfg).unwrap();
    let _ = p.solve_static();
    let g = p.current_grid_a(0);
    let n = 2*sp+1;
    let mut wg = 0.0f64; let mut at = (0,0);
    for i in 0..9 { for j in 0..n { let a = g[i*n+j]; let b = g[i*n+n-1-j]; let d = (a.y+b.y).abs().max((a.x-b.x).abs()).max((a.z-b.z).abs()); if d > wg { wg = d; at = (i,j);} } }
    println!("{el} {sp}: grid asym {wg:e} at {at:?} {:?} {:?}", g[at.0*n+at.1].as_slice(), g[at.0*n+n-1-at.1].as_slice());
    }
}
