//! `[structure]` TOML for the beam tests, built from parameters: one section, one straight
//! member, one nodal load, and the `[structure]` header. Each builder writes exactly the keys the
//! config schema asks for (`config/README.md`, `[structure]`), so a test states only what its case
//! changes. Floats are written with `{:?}`, which always gives a TOML float that reads back as the
//! same `f64`.

#![allow(dead_code)] // each test binary uses the part it needs

/// A `[f64]` as a TOML array of floats.
fn array(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
    format!("[{}]", items.join(", "))
}

/// `[structure]` with the given clamped member ends.
pub fn structure(clamped_nodes: &[&str]) -> String {
    let names: Vec<String> = clamped_nodes.iter().map(|n| format!("{n:?}")).collect();
    format!("[structure]\nclamped_nodes = [{}]\n", names.join(", "))
}

/// A `[[structure.sections]]` given by its six stiffnesses and five mass properties.
#[derive(Clone, Debug)]
pub struct Section {
    pub name: &'static str,
    pub ea_n: f64,
    pub ga_edge_n: f64,
    pub ga_flap_n: f64,
    pub gj_n_m2: f64,
    pub ei_flap_n_m2: f64,
    pub ei_edge_n_m2: f64,
    pub mass_per_length_kg_m: f64,
    pub inertia_torsion_kg_m: f64,
    pub inertia_flap_kg_m: f64,
    pub inertia_edge_kg_m: f64,
    pub mass_axis_offset_m: [f64; 2],
}

impl Section {
    /// Patil's HALE wing section (docs/verification.md, "Patil's HALE wing": GJ 1e4, EI flap
    /// 2e4, EI chordwise 4e6 N·m², 0.75 kg/m, 0.1 kg·m about the elastic axis, mass on the
    /// reference line), with axial and shear stiffness 1e9 N (the source gives none: stiff
    /// enough not to matter) and the torsional inertia split 0.001 / 0.099 kg·m between flap
    /// and chordwise rotary inertia. Named `"s"`.
    pub fn patil() -> Self {
        Self {
            name: "s",
            ea_n: 1.0e9,
            ga_edge_n: 1.0e9,
            ga_flap_n: 1.0e9,
            gj_n_m2: 1.0e4,
            ei_flap_n_m2: 2.0e4,
            ei_edge_n_m2: 4.0e6,
            mass_per_length_kg_m: 0.75,
            inertia_torsion_kg_m: 0.1,
            inertia_flap_kg_m: 0.001,
            inertia_edge_kg_m: 0.099,
            mass_axis_offset_m: [0.0, 0.0],
        }
    }

    /// The section as a `[[structure.sections]]` table.
    pub fn toml(&self) -> String {
        format!(
            "[[structure.sections]]\nname = {:?}\nea_n = {:?}\nga_edge_n = {:?}\nga_flap_n = {:?}\n\
             gj_n_m2 = {:?}\nei_flap_n_m2 = {:?}\nei_edge_n_m2 = {:?}\nmass_per_length_kg_m = {:?}\n\
             inertia_torsion_kg_m = {:?}\ninertia_flap_kg_m = {:?}\ninertia_edge_kg_m = {:?}\n\
             mass_axis_offset_m = {}\n",
            self.name,
            self.ea_n,
            self.ga_edge_n,
            self.ga_flap_n,
            self.gj_n_m2,
            self.ei_flap_n_m2,
            self.ei_edge_n_m2,
            self.mass_per_length_kg_m,
            self.inertia_torsion_kg_m,
            self.inertia_flap_kg_m,
            self.inertia_edge_kg_m,
            array(&self.mass_axis_offset_m),
        )
    }
}

/// A `[[structure.members]]` along one straight segment from `from_m` to `to_m`.
#[derive(Clone, Debug)]
pub struct Straight {
    pub name: &'static str,
    pub section: &'static str,
    pub start_node: &'static str,
    pub end_node: &'static str,
    pub elements: usize,
    pub section_y_axis: [f64; 3],
    pub from_m: [f64; 3],
    pub to_m: [f64; 3],
}

impl Straight {
    /// A member `"beam"` of section `"s"` from `"root"` at the origin to `"tip"` at `to_m`, its
    /// section y axis `section_y_axis`.
    pub fn cantilever(elements: usize, to_m: [f64; 3], section_y_axis: [f64; 3]) -> Self {
        Self {
            name: "beam",
            section: "s",
            start_node: "root",
            end_node: "tip",
            elements,
            section_y_axis,
            from_m: [0.0; 3],
            to_m,
        }
    }

    /// The member as a `[[structure.members]]` table.
    pub fn toml(&self) -> String {
        format!(
            "[[structure.members]]\nname = {:?}\nsection = {:?}\nstart_node = {:?}\n\
             end_node = {:?}\nelements = {}\nsection_y_axis = {}\nstraight_m = [{}, {}]\n",
            self.name,
            self.section,
            self.start_node,
            self.end_node,
            self.elements,
            array(&self.section_y_axis),
            array(&self.from_m),
            array(&self.to_m),
        )
    }
}

/// A `[[structure.loads]]` at a named node: force (N) and moment (N·m), dead or follower.
pub fn load(node: &str, force_n: [f64; 3], moment_n_m: [f64; 3], follower: bool) -> String {
    format!(
        "[[structure.loads]]\nnode = {node:?}\nforce_n = {}\nmoment_n_m = {}\nfollower = {follower}\n",
        array(&force_n),
        array(&moment_n_m),
    )
}

/// A `[[structure.lumped_masses]]` at a named node, a point mass (no inertia of its own).
pub fn point_mass(node: &str, mass_kg: f64, offset_m: [f64; 3]) -> String {
    format!(
        "[[structure.lumped_masses]]\nnode = {node:?}\nmass_kg = {mass_kg:?}\noffset_m = {}\n\
         inertia_kg_m2 = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\n",
        array(&offset_m),
    )
}

/// `toml` without the line that sets `key` (to leave out a required key); panics when no line
/// sets it, so a test cannot silently keep the key.
pub fn without_key(toml: &str, key: &str) -> String {
    let prefix = format!("{key} = ");
    let kept: Vec<&str> = toml.lines().filter(|l| !l.starts_with(&prefix)).collect();
    assert!(kept.len() < toml.lines().count(), "no line sets {key}");
    kept.join("\n") + "\n"
}
