//! `tandem schema`: the JSON Schema of scenario files, generated from the types they are read into.
//! The committed copy (docs/scenario.schema.json, which `.taplo.toml` gives editors) must be its
//! output; every shipped scenario must validate against it and a broken one must not; and
//! docs/SCENARIOS.md must name every key it has, so neither can go stale.
mod common;

use std::collections::BTreeSet;

use common::{repo, tandem};

fn schema_file() -> std::path::PathBuf {
    repo().join("docs/scenario.schema.json")
}

fn scenario_files() -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = ["scenes", "scenes/ci"]
        .iter()
        .flat_map(|d| std::fs::read_dir(repo().join(d)).unwrap().map(|e| e.unwrap().path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

fn as_json(toml_text: &str) -> serde_json::Value {
    serde_json::to_value(toml_text.parse::<toml::Table>().unwrap()).unwrap()
}

#[test]
fn the_committed_schema_is_what_tandem_schema_prints() {
    let out = tandem(&["schema"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let committed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(schema_file()).unwrap()).unwrap();
    assert!(
        printed == committed,
        "docs/scenario.schema.json is stale: run `./target/release/tandem schema > docs/scenario.schema.json`"
    );
}

#[test]
fn every_shipped_scenario_validates_and_a_broken_one_does_not() {
    let mut schemas = boon::Schemas::new();
    let mut compiler = boon::Compiler::new();
    let index = compiler
        .compile(schema_file().to_str().unwrap(), &mut schemas)
        .unwrap_or_else(|e| panic!("{e}"));
    let files = scenario_files();
    assert!(files.len() >= 15, "{files:?}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        if let Err(e) = schemas.validate(&as_json(&text), index) {
            panic!("{}: {e}", f.display());
        }
    }
    let good = std::fs::read_to_string(repo().join("scenes/indoor_tracking.toml")).unwrap();
    for (what, broken) in [
        ("an unknown key", good.replacen("[ugv]\n", "[ugv]\nwheels = 6\n", 1)),
        ("a wrong type", good.replacen("duration_s = ", "duration_s = \"long\" #", 1)),
        ("an unknown kind", good.replacen("kind = \"circle\"", "kind = \"loop-the-loop\"", 1)),
        ("a missing key", good.replacen("seed = ", "# seed = ", 1)),
    ] {
        assert_ne!(broken, good, "{what}: the test's edit did not apply");
        assert!(schemas.validate(&as_json(&broken), index).is_err(), "{what} passed the schema");
    }
}

/// Every property name in the schema, through its definitions.
fn property_names(v: &serde_json::Value, out: &mut BTreeSet<String>) {
    match v {
        serde_json::Value::Object(m) => {
            if let Some(serde_json::Value::Object(props)) = m.get("properties") {
                out.extend(props.keys().cloned());
            }
            m.values().for_each(|v| property_names(v, out));
        }
        serde_json::Value::Array(a) => a.iter().for_each(|v| property_names(v, out)),
        _ => {}
    }
}

#[test]
fn the_scenario_docs_name_every_key_of_the_schema() {
    let schema: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(schema_file()).unwrap()).unwrap();
    let docs = std::fs::read_to_string(repo().join("docs/SCENARIOS.md")).unwrap();
    let mut names = BTreeSet::new();
    property_names(&schema, &mut names);
    // The words in the docs' code spans: `smooth_s = 0.2`, `[uav.wind]`, `at` all name their keys.
    let words: BTreeSet<&str> = docs
        .split('`')
        .skip(1)
        .step_by(2)
        .flat_map(|span| span.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')))
        .collect();
    let missing: Vec<_> = names.iter().filter(|n| !words.contains(n.as_str())).collect();
    assert!(missing.is_empty(), "docs/SCENARIOS.md does not describe: {missing:?}");
}
