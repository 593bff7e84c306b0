//! A bounded fuzz of the configuration parser (issue 18): the shipped `config/*.toml` files are
//! mutated line by line (lines deleted or duplicated, values replaced by 0, -1, 1e308, nan, inf,
//! huge integers, strings, booleans and empty arrays or tables) and each result is parsed and
//! validated, and, when it validates, the constructors that allocate from a configuration run
//! (`Uvlm::new`, `Beam::from_config`), guarded by the lattice's memory estimate. Nothing may
//! panic or abort: a bad configuration is an error.
//!
//! 256 cases by default (a few seconds); `PROPTEST_CASES=N` runs more.

use aeroplant::aero::Uvlm;
use aeroplant::structure::Beam;
use proptest::prelude::*;
use proptest::test_runner::{Config as ProptestConfig, TestRunner};

/// Largest estimated lattice the test builds (the machine's memory stays the config's limit).
const BUILD_LIMIT_BYTES: f64 = 64.0 * 1024.0 * 1024.0;

/// Values swapped in for a line's value: edge numbers, wrong types, nonsense.
const REPLACEMENTS: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "1e-300",
    "99999999999999999999",
    "18446744073709551615",
    "4096",
    "100000",
    "\"x\"",
    "\"\"",
    "true",
    "[]",
    "[nan, nan, nan]",
    "{}",
];

#[derive(Debug, Clone)]
enum Mutation {
    Delete(usize),
    Duplicate(usize),
    /// Replace the value after `=` of a line.
    Value(usize, usize),
    /// Replace the first number of a line (also inside arrays and inline tables).
    Number(usize, usize),
}

fn shipped() -> Vec<(String, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let mut out: Vec<(String, String)> = std::fs::read_dir(&dir)
        .expect("config directory")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "toml")
                && p.file_name().is_some_and(|n| n != "iceoryx2.toml")
        })
        .map(|p| {
            let text = std::fs::read_to_string(&p).expect("readable config");
            (p.display().to_string(), text)
        })
        .collect();
    out.sort();
    out
}

fn mutate(text: &str, mutations: &[Mutation]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for m in mutations {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match *m {
            Mutation::Delete(i) => {
                lines.remove(i % n);
            }
            Mutation::Duplicate(i) => {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
            Mutation::Value(i, r) => {
                let l = &mut lines[i % n];
                if let Some(eq) = l.find('=') {
                    *l = format!("{}= {}", &l[..eq], REPLACEMENTS[r % REPLACEMENTS.len()]);
                }
            }
            Mutation::Number(i, r) => {
                let l = &mut lines[i % n];
                let start = l
                    .char_indices()
                    .skip_while(|&(_, c)| c != '=')
                    .find(|&(_, c)| c.is_ascii_digit())
                    .map(|(k, _)| k);
                if let Some(s) = start {
                    let end = l[s..]
                        .find(|c: char| {
                            !(c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '+')
                        })
                        .map_or(l.len(), |e| s + e);
                    l.replace_range(s..end, REPLACEMENTS[r % REPLACEMENTS.len()]);
                }
            }
        }
    }
    lines.join("\n")
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Delete),
        any::<usize>().prop_map(Mutation::Duplicate),
        (any::<usize>(), any::<usize>()).prop_map(|(i, r)| Mutation::Value(i, r)),
        (any::<usize>(), any::<usize>()).prop_map(|(i, r)| Mutation::Number(i, r)),
    ]
}

/// Parses, validates and, when valid, builds what allocates from the configuration.
fn exercise(text: &str) {
    let Ok(cfg) = aeroplant::config::from_str(text, "fuzz") else {
        return;
    };
    if let (Some(aero), Some(flight)) = (&cfg.aero, &cfg.flight) {
        if aero.memory_estimate().total_bytes() <= BUILD_LIMIT_BYTES {
            let _ = Uvlm::new(aero, flight);
        }
    }
    if let Some(s) = &cfg.structure {
        let _ = Beam::from_config(s);
    }
}

#[test]
fn mutated_shipped_configs_never_panic() {
    let configs = shipped();
    assert!(configs.len() >= 5, "shipped configs: {}", configs.len());
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let mut runner = TestRunner::new(ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let strategy = (
        0..configs.len(),
        proptest::collection::vec(mutation(), 1..6),
    );
    runner
        .run(&strategy, |(file, mutations)| {
            let text = mutate(&configs[file].1, &mutations);
            exercise(&text);
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
}

/// The shipped configurations themselves validate and build (the fuzz starts from valid text).
#[test]
fn shipped_configs_validate_and_build() {
    for (name, text) in shipped() {
        let cfg = aeroplant::config::from_str(&text, &name).unwrap_or_else(|e| panic!("{e}"));
        assert!(cfg.aero.is_some() || cfg.structure.is_some(), "{name}");
        exercise(&text);
    }
}
