//! Bad `[structure]` input: each error names the key and the value (the issue's "Bad input").

use aeroplant::config::{self, ConfigError};

#[path = "common/configs.rs"]
mod configs;
use configs::{Section, Straight};

/// Patil's wing section, valid.
fn section() -> String {
    Section::patil().toml()
}

/// A 16 m member along +y of a, 4 elements, valid.
fn member() -> String {
    Straight::cantilever(4, [0.0, 16.0, 0.0], [-1.0, 0.0, 0.0]).toml()
}

fn errors(text: &str) -> String {
    match config::from_str(text, "test") {
        Err(e @ ConfigError::Invalid { .. }) => e.to_string(),
        Err(other) => panic!("expected a validation error, got {other}"),
        Ok(_) => panic!("expected a validation error, the config was accepted"),
    }
}

fn assert_names(message: &str, key: &str, value: &str) {
    println!("{message}");
    assert!(
        message.contains(key),
        "error does not name {key}: {message}"
    );
    assert!(
        message.contains(value),
        "error does not give the value {value}: {message}"
    );
}

/// A stiffness matrix with a negative eigenvalue (EI flap −2e4).
#[test]
fn non_positive_definite_stiffness_matrix() {
    let text = format!(
        r#"
[structure]
clamped_nodes = ["root"]
[[structure.sections]]
name = "s"
stiffness_matrix_si = [
  [1e9, 0, 0, 0, 0, 0], [0, 1e9, 0, 0, 0, 0], [0, 0, 1e9, 0, 0, 0],
  [0, 0, 0, 1e4, 0, 0], [0, 0, 0, 0, -2e4, 0], [0, 0, 0, 0, 0, 4e6]]
mass_per_length_kg_m = 0.75
inertia_torsion_kg_m = 0.1
inertia_flap_kg_m = 0.001
inertia_edge_kg_m = 0.099
mass_axis_offset_m = [0.0, 0.0]
{}"#,
        member()
    );
    let e = errors(&text);
    assert_names(&e, "structure.sections.0.stiffness_matrix_si", "-20000");
    assert!(e.contains("positive definite"));
}

/// A mass-axis offset so large that the inertia about the mass axis turns negative:
/// 0.75 kg/m × (1 m)² > 0.1 kg·m.
#[test]
fn non_positive_definite_mass_matrix() {
    let offset = Section {
        mass_axis_offset_m: [1.0, 0.0],
        ..Section::patil()
    };
    let text = format!(
        "{}{}{}",
        configs::structure(&["root"]),
        offset.toml(),
        member()
    );
    let e = errors(&text);
    assert_names(&e, "structure.sections.0.mass_axis_offset_m", "[1.0, 0.0]");
    assert!(e.contains("positive definite"));
}

/// Two coincident points in a point list give a zero-length element.
#[test]
fn zero_length_element() {
    let member = r#"
[[structure.members]]
name = "beam"
section = "s"
start_node = "root"
end_node = "tip"
section_y_axis = [-1.0, 0.0, 0.0]
points_m = [[0.0, 0.0, 0.0], [0.0, 8.0, 0.0], [0.0, 8.0, 0.0], [0.0, 16.0, 0.0]]
"#;
    let e = errors(&format!(
        "{}{}{member}",
        configs::structure(&["root"]),
        section()
    ));
    assert_names(&e, "structure.members.0.points_m", "zero-length element 1");
    assert!(e.contains("[0.0, 8.0, 0.0]"));
}

/// A second member whose ends join nothing.
#[test]
fn member_attached_to_nothing() {
    let stray = Straight {
        name: "stray",
        start_node: "a",
        end_node: "b",
        ..Straight::cantilever(4, [0.0, 16.0, 0.0], [-1.0, 0.0, 0.0])
    };
    let e = errors(&format!(
        "{}{}{}{}",
        configs::structure(&["root"]),
        section(),
        member(),
        stray.toml()
    ));
    assert_names(&e, "structure.members.1", "\"a\"");
    assert!(e.contains("attached to nothing"));
}

/// Loads on a node index past the last node and on a name that is no member end; both are
/// reported at once.
#[test]
fn load_on_a_node_that_does_not_exist() {
    let loads = r#"
[[structure.loads]]
node_index = 99
force_n = [0.0, 0.0, 1.0]
moment_n_m = [0.0, 0.0, 0.0]
follower = false

[[structure.loads]]
node = "nowhere"
force_n = [0.0, 0.0, 1.0]
moment_n_m = [0.0, 0.0, 0.0]
follower = false
"#;
    let e = errors(&format!(
        "{}{}{}{loads}",
        configs::structure(&["root"]),
        section(),
        member()
    ));
    assert_names(&e, "structure.loads.0.node_index", "99");
    assert_names(&e, "structure.loads.1.node", "\"nowhere\"");
    assert!(e.contains("2 violation(s)"));
}

/// A physical parameter cannot be left out (no silent default) and a bad value is named.
#[test]
fn missing_and_negative_section_properties() {
    let negative = Section {
        ei_flap_n_m2: -5.0,
        ..Section::patil()
    };
    let section = configs::without_key(&negative.toml(), "gj_n_m2");
    let e = errors(&format!(
        "{}{section}{}",
        configs::structure(&["root"]),
        member()
    ));
    assert_names(&e, "structure.sections.0.gj_n_m2", "missing");
    assert_names(&e, "structure.sections.0.ei_flap_n_m2", "-5");
}

/// The shipped configurations validate.
#[test]
fn shipped_configs_are_valid() {
    for f in ["config/hale-wing.toml", "config/goland.toml"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(f);
        let cfg = config::load(&path).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(cfg.structure.is_some());
    }
}
