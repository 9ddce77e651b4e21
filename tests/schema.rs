//! `tandem schema`: the JSON Schema of scenario files, generated from the types they are read into.
//! The committed copy (docs/scenario.schema.json, which `.taplo.toml` gives editors) must be its
//! output; every shipped scenario must validate against it and a broken one must not. Every
//! default has one source, its type's `Default`, which the schema carries: a key's description
//! (its rustdoc) and docs/SCENARIOS.md must state the same, and the docs must describe every key
//! in its own table's section, so neither can go stale.
mod common;

use serde_json::Value;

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

/// The schema a `$ref` names (an optional table's, of `anyOf` it or null), or the node itself.
fn resolve<'a>(schema: &'a Value, node: &'a Value) -> &'a Value {
    let optional = node
        .get("anyOf")
        .and_then(Value::as_array)
        .and_then(|a| a.iter().find(|v| v["type"] != "null"));
    let node = optional.unwrap_or(node);
    match node.get("$ref").and_then(Value::as_str).and_then(|r| r.strip_prefix("#/$defs/")) {
        Some(name) => &schema["$defs"][name],
        None => node,
    }
}

/// Every table of the schema by its key path (`tracker.roi`), with its properties: a tagged
/// table's are all its kinds' (a key two kinds share is listed once a kind).
fn tables(schema: &Value) -> Vec<(String, Vec<(String, Value)>)> {
    fn walk(schema: &Value, node: &Value, at: &str, out: &mut Vec<(String, Vec<(String, Value)>)>) {
        let node = resolve(schema, node);
        let variants: Vec<&Value> = match node.get("oneOf").and_then(Value::as_array) {
            Some(v) => v.iter().map(|v| resolve(schema, v)).collect(),
            None => vec![node],
        };
        let mut props = Vec::new();
        for v in variants {
            for (k, p) in v.get("properties").and_then(Value::as_object).into_iter().flatten() {
                props.push((k.clone(), p.clone()));
            }
        }
        if props.is_empty() {
            return;
        }
        for (k, p) in &props {
            let path = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
            let items = p.get("items").filter(|_| p["type"] == "array");
            walk(schema, items.unwrap_or(p), &path, out);
        }
        out.push((at.to_string(), props));
    }
    let mut out = Vec::new();
    walk(schema, schema, "", &mut out);
    out
}

/// A value as docs write it (`0.3`, `[0.62, 0.68]`, `"auto"`, `` `auto` ``, `true`, `none`)
/// against a default; None when the text is not a value (words, `inf`).
fn states(text: &str, default: &Value) -> Option<bool> {
    let t = text.trim().trim_matches('`');
    let number = |s: &str| s.trim().trim_matches('`').parse::<f64>().ok();
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    if let Some(inner) = t.strip_prefix('[') {
        let items: Vec<f64> =
            inner.split(']').next()?.split(',').map(number).collect::<Option<_>>()?;
        let want: Vec<f64> = default.as_array()?.iter().filter_map(Value::as_f64).collect();
        return Some(
            items.len() == want.len() && items.iter().zip(&want).all(|(a, b)| same(*a, *b)),
        );
    }
    if let Some(q) = t.strip_prefix('"') {
        return Some(default.as_str() == Some(q.split('"').next()?));
    }
    let word = t.split(|c: char| c.is_whitespace() || matches!(c, ',' | ';' | ':' | ')')).next()?;
    match word {
        "true" | "false" => Some(default.as_bool() == Some(word == "true")),
        "none" => Some(default.is_null() || default.as_array().is_some_and(Vec::is_empty)),
        _ => {
            let x = number(word)?;
            Some(match default {
                // A scalar stated for an array default: every item.
                Value::Array(a) => a.iter().all(|v| v.as_f64().is_some_and(|v| same(x, v))),
                d => d.as_f64().is_some_and(|d| same(x, d)),
            })
        }
    }
}

fn schema() -> Value {
    serde_json::from_str(&std::fs::read_to_string(schema_file()).unwrap()).unwrap()
}

/// The defaults a description states (`... (default 64: down to 0.3 m)`), against the schema's.
fn description_drift(schema: &Value) -> Vec<String> {
    let mut drift = Vec::new();
    for (table, props) in tables(schema) {
        for (key, p) in props {
            let (Some(default), Some(text)) = (p.get("default"), p["description"].as_str()) else {
                continue;
            };
            for (i, _) in text.match_indices("default ") {
                let stated = text[i + "default ".len()..].trim_start_matches(": ");
                if states(stated, default) == Some(false) {
                    let said: String = stated.chars().take(24).collect();
                    drift.push(format!("{table}.{key}: its rustdoc says \"default {said}…\", its Default is {default}"));
                }
            }
        }
    }
    drift
}

#[test]
fn every_default_a_key_documents_is_its_types_default() {
    let drift = description_drift(&schema());
    assert!(
        drift.is_empty(),
        "documented defaults that are not the Default:\n{}",
        drift.join("\n")
    );
    // The check itself: a rustdoc that states another default is caught.
    let mut wrong = schema();
    let p = &mut wrong["$defs"]["StereoSpec"]["properties"]["dot_sigma_px"];
    p["description"] = "A dot's Gaussian radius, pixels (default 0.8).".into();
    assert_eq!(description_drift(&wrong).len(), 1, "a drifted default passed");
}

/// The docs cut into sections by the table each describes: a heading or a paragraph that opens
/// with `` `[a.b]` `` (or several: `` `[lidar.clock]` and `[camera.clock]` ``) starts one; a
/// heading without one is the top level.
fn sections(docs: &str) -> Vec<(Vec<String>, String)> {
    let mut out: Vec<(Vec<String>, String)> = vec![(vec![String::new()], String::new())];
    for block in docs.split("\n\n") {
        let opens = block.starts_with('#') || block.starts_with("`[");
        let first_line = block.lines().next().unwrap_or_default();
        let names: Vec<String> = first_line
            .split('`')
            .skip(1)
            .step_by(2)
            .filter_map(|span| {
                span.strip_prefix('[')?
                    .strip_suffix(']')
                    .map(|s| s.trim_matches(['[', ']']).to_string())
            })
            .collect();
        if opens && (block.starts_with('#') || !names.is_empty()) {
            out.push((if names.is_empty() { vec![String::new()] } else { names }, String::new()));
        }
        let last = out.last_mut().expect("one section");
        last.1.push_str(block);
        last.1.push_str("\n\n");
    }
    out
}

/// What a section says of its keys: each key a code span names, and the defaults it states —
/// a table's `default` column, `default N` in a `type` column, `key = value` in prose.
fn stated(text: &str) -> (Vec<String>, Vec<(String, String)>) {
    let mut named = Vec::new();
    let mut values = Vec::new();
    let words = |span: &str| -> Vec<String> {
        span.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).map(str::to_string).collect()
    };
    for block in text.split("\n\n") {
        if !block.starts_with('|') {
            // Prose: its code spans, which may run over a line break.
            let prose = block.replace('\n', " ");
            for span in prose.split('`').skip(1).step_by(2) {
                match span.split_once(" = ") {
                    Some((k, v)) if k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') => {
                        named.push(k.to_string());
                        values.push((k.to_string(), v.to_string()));
                    }
                    _ => named.extend(words(span)),
                }
            }
            continue;
        }
        let mut default_column = None;
        for line in block.lines() {
            let cells: Vec<&str> = line.trim_matches('|').split(" | ").map(str::trim).collect();
            if cells.first() == Some(&"key") {
                default_column = cells.iter().position(|c| *c == "default");
                continue;
            }
            for cell in &cells {
                cell.split('`').skip(1).step_by(2).for_each(|span| named.extend(words(span)));
            }
            let keys: Vec<String> =
                cells[0].split('`').skip(1).step_by(2).map(str::to_string).collect();
            let cell =
                default_column.and_then(|c| cells.get(c)).map(|c| c.to_string()).or_else(|| {
                    cells.get(1).and_then(|c| c.split("default ").nth(1)).map(str::to_string)
                });
            let Some(cell) = cell else { continue };
            // One value for each key, split at the commas outside brackets; or one for all.
            let mut parts = vec![String::new()];
            let mut depth = 0;
            for ch in cell.chars() {
                match ch {
                    '[' => depth += 1,
                    ']' => depth -= 1,
                    ',' if depth == 0 => {
                        parts.push(String::new());
                        continue;
                    }
                    _ => {}
                }
                parts.last_mut().expect("a part").push(ch);
            }
            for (i, k) in keys.iter().enumerate() {
                let v = if parts.len() == keys.len() { &parts[i] } else { &cell };
                values.push((k.clone(), v.clone()));
            }
        }
    }
    (named, values)
}

/// What the docs leave undescribed or state wrongly: each schema table's keys must be named in
/// its own section (or, where it has none, in the nearest enclosing table's), and every default
/// a section states for one of its keys must be the schema's.
fn docs_drift(schema: &Value, docs: &str) -> Vec<String> {
    let sections = sections(docs);
    let has_section = |t: &str| sections.iter().any(|(names, _)| names.iter().any(|n| n == t));
    let tables = tables(schema);
    let mut drift = Vec::new();
    for (table, props) in &tables {
        // The table's own section, else its nearest ancestor's.
        let mut at = table.clone();
        let text: String = loop {
            let text: String = sections
                .iter()
                .filter(|(names, _)| names.contains(&at))
                .map(|(_, t)| t.as_str())
                .collect();
            if !text.is_empty() || at.is_empty() {
                break text;
            }
            at = at.rsplit_once('.').map_or(String::new(), |(parent, _)| parent.to_string());
        };
        let (named, values) = stated(&text);
        for (key, p) in props {
            let path = if table.is_empty() { key.clone() } else { format!("{table}.{key}") };
            // A table of its own is described in its own section.
            if tables.iter().any(|(t, _)| *t == path) && has_section(&path) {
                continue;
            }
            if key != "kind" && !named.contains(key) {
                drift.push(format!("`{path}` is not described in the docs' `[{at}]` section"));
            }
            let Some(default) = p.get("default") else { continue };
            // A key of several kinds may have a default each (`hold_s`): the docs state one of them.
            let defaults: Vec<&Value> = props
                .iter()
                .filter(|(k, _)| k == key)
                .filter_map(|(_, p)| p.get("default"))
                .collect();
            for (_, v) in values.iter().filter(|(k, _)| k == key && k != "kind") {
                if defaults.iter().all(|d| states(v, d) == Some(false)) {
                    drift.push(format!(
                        "`{table}.{key}`: the docs state `{}`, its Default is {default}",
                        v.trim()
                    ));
                }
            }
        }
    }
    drift.sort();
    drift.dedup();
    drift
}

#[test]
fn the_scenario_docs_describe_every_key_in_its_own_section_with_its_default() {
    let docs = std::fs::read_to_string(repo().join("docs/SCENARIOS.md")).unwrap();
    let drift = docs_drift(&schema(), &docs);
    assert!(drift.is_empty(), "docs/SCENARIOS.md does not match the schema:\n{}", drift.join("\n"));
    // The check itself: a wrong default in a table and a key moved out of its section are caught.
    let wrong = docs.replacen("| `disparities` | 64 |", "| `disparities` | 48 |", 1);
    assert_ne!(wrong, docs, "the test's edit did not apply");
    assert!(docs_drift(&schema(), &wrong).iter().any(|d| d.contains("camera.stereo.disparities")));
    let moved = docs.replacen("| `speckle_px` |", "| `speckles_px` |", 1);
    assert!(docs_drift(&schema(), &moved).iter().any(|d| d.contains("camera.stereo.speckle_px")));
}
