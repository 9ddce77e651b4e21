//! Overlays and `--set`: each laid key by key over the scenario file's table before it is read,
//! remembering which key came from where so that an error blames the right source.
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::error::{Error, Result};

/// A key as its segments: `uav.circle.radius_m`, or `expect."uav.max_error_m"` with a quoted
/// segment that holds dots.
pub type KeyPath = Vec<String>;

/// Reads a key written as in TOML (dotted, segments quoted where they hold dots) by TOML's rules.
pub fn parse_key(key: &str) -> std::result::Result<KeyPath, String> {
    let bad = || format!("`{key}`: expected a dotted key such as uav.circle.radius_m");
    let table: toml::Table = format!("{key} = 0").parse().map_err(|_| bad())?;
    let (mut path, mut t) = (Vec::new(), &table);
    loop {
        let mut entries = t.iter();
        let (Some((k, v)), None) = (entries.next(), entries.next()) else { return Err(bad()) };
        path.push(k.clone());
        match v {
            toml::Value::Table(inner) => t = inner,
            toml::Value::Integer(0) => return Ok(path),
            _ => return Err(bad()),
        }
    }
}

/// A key path as it is written in TOML (segments that are not bare keys quoted).
pub fn key_string(path: &[String]) -> String {
    let bare = |k: &str| {
        !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    };
    path.iter()
        .map(|k| if bare(k) { k.clone() } else { format!("{k:?}") })
        .collect::<Vec<_>>()
        .join(".")
}

/// Parses `KEY=VALUE`; the value is read as a TOML value, or as a string if it is not one.
fn parse_override(s: &str) -> std::result::Result<(KeyPath, toml::Value), String> {
    let (key, value) = s.split_once('=').ok_or_else(|| format!("`{s}`: expected KEY=VALUE"))?;
    let path = parse_key(key.trim())?;
    let value = value.trim();
    let parsed = format!("v = {value}").parse::<toml::Table>().ok().and_then(|mut t| t.remove("v"));
    Ok((path, parsed.unwrap_or_else(|| toml::Value::String(value.to_string()))))
}

/// The leaves of a TOML table as key paths (arrays are leaves).
fn leaves(prefix: &[String], v: &toml::Value, out: &mut Vec<(KeyPath, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                leaves(&[prefix, std::slice::from_ref(k)].concat(), v, out);
            }
        }
        leaf => out.push((prefix.to_vec(), leaf.clone())),
    }
}

/// Lays `over` on `table` (both scenario roots) key by key, as an overlay is laid: each of its
/// leaves set at its path, except that a tagged table given another `kind` (its own, or left out,
/// its default) replaces the one it lands on whole, since another kind has other keys. The leaf
/// paths set; on failure, the path that failed and why.
pub fn lay_over(
    table: &mut toml::Table,
    over: &toml::Table,
) -> std::result::Result<Vec<KeyPath>, (KeyPath, String)> {
    drop_other_kinds(table, over, &[]);
    let mut found = Vec::new();
    leaves(&[], &toml::Value::Table(over.clone()), &mut found);
    for (path, value) in &found {
        set_path(table, path, value.clone()).map_err(|msg| (path.clone(), msg))?;
    }
    Ok(found.into_iter().map(|(path, _)| path).collect())
}

/// Removes each table of `table` (at key path `at`) that `over` gives another kind.
fn drop_other_kinds(table: &mut toml::Table, over: &toml::Table, at: &[String]) {
    for (k, v) in over {
        let Some(o) = v.as_table() else { continue };
        let path = [at, std::slice::from_ref(k)].concat();
        let kind = |t: &toml::Table| {
            t.get("kind")
                .and_then(toml::Value::as_str)
                .map(str::to_owned)
                .or_else(|| default_kind(&path))
        };
        let other = matches!(table.get(k), Some(toml::Value::Table(t)) if o.contains_key("kind") && kind(o) != kind(t));
        if other {
            table.remove(k);
        } else if let Some(toml::Value::Table(t)) = table.get_mut(k) {
            drop_other_kinds(t, o, &path);
        }
    }
}

/// Sets the value at a key path, making the tables on the way.
pub fn set_path(
    table: &mut toml::Table,
    path: &[String],
    value: toml::Value,
) -> std::result::Result<(), String> {
    let (last, parents) = path.split_last().ok_or("empty key")?;
    let mut t = table;
    for (i, p) in parents.iter().enumerate() {
        let entry = t.entry(p.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{}` is not a table", key_string(&parents[..=i])))?;
    }
    t.insert(last.clone(), value);
    Ok(())
}

/// The tagged tables whose `kind` may be left out for its default, by key path, with that
/// kind: every tagged table (`oneOf` in the schema) whose default, its owner's `Default`, is
/// given. A `--set` or overlay can then reach a key inside (`--set tracker.noise.q_vel=3`)
/// without restating the kind.
fn default_kinds() -> &'static [(KeyPath, String)] {
    static KINDS: OnceLock<Vec<(KeyPath, String)>> = OnceLock::new();
    KINDS.get_or_init(|| {
        let schema = super::json_schema();
        let mut found = Vec::new();
        defaults_with_kind(&schema, &schema, &mut Vec::new(), &mut found);
        found
    })
}

fn default_kind(path: &[String]) -> Option<String> {
    default_kinds().iter().find(|(p, _)| p == path).map(|(_, kind)| kind.clone())
}

/// Walks the schema's properties (through `$ref`s) from `node` at `at`, collecting each property
/// whose default is a table with a `kind`.
fn defaults_with_kind(
    root: &serde_json::Value,
    node: &serde_json::Value,
    at: &mut KeyPath,
    found: &mut Vec<(KeyPath, String)>,
) {
    fn resolve<'a>(
        root: &'a serde_json::Value,
        node: &'a serde_json::Value,
    ) -> Option<&'a serde_json::Value> {
        match node.get("$ref").and_then(|r| r.as_str()) {
            Some(r) => r.strip_prefix("#/$defs/").and_then(|d| root["$defs"].get(d)),
            None => Some(node),
        }
    }
    let Some(props) =
        resolve(root, node).and_then(|n| n.get("properties")).and_then(|p| p.as_object())
    else {
        return;
    };
    for (name, prop) in props {
        at.push(name.clone());
        let tagged = resolve(root, prop).is_some_and(|p| p.get("oneOf").is_some());
        if let Some(kind) =
            prop.pointer("/default/kind").and_then(|k| k.as_str()).filter(|_| tagged)
        {
            found.push((at.clone(), kind.to_string()));
        }
        defaults_with_kind(root, prop, at, found);
        at.pop();
    }
}

/// The scenario file with its overlays and `--set` keys laid over it, each tagged table left
/// without its `kind` given its default one; and where each key set came from.
pub(super) fn layers(
    file: &Path,
    overlays: &[PathBuf],
    overrides: &[String],
) -> Result<(toml::Table, Vec<(String, PathBuf)>)> {
    let read = |f: &Path, what: &str| -> Result<toml::Table> {
        let text = tracker::file::read_text(f, &format!("the {what}"), tracker::file::TEXT_LIMIT)
            .map_err(|e| Error::Input {
            file: f.to_path_buf(),
            msg: format!("{e}; expected a TOML file"),
        })?;
        text.parse().map_err(|e: toml::de::Error| Error::Input {
            file: f.to_path_buf(),
            msg: format!("not valid TOML: {}", e.to_string().trim_end()),
        })
    };
    let mut table = read(file, "scenario")?;
    // Where each overridden key came from, for the error messages.
    let mut origins: Vec<(String, PathBuf)> = Vec::new();
    for o in overlays {
        let set = lay_over(&mut table, &read(o, "overlay")?).map_err(|(path, msg)| {
            Error::Scenario { file: o.clone(), key: key_string(&path), msg }
        })?;
        origins.extend(set.iter().map(|path| (key_string(path), o.clone())));
    }
    for o in overrides {
        let bad =
            |msg: String| Error::Scenario { file: PathBuf::from("--set"), key: o.clone(), msg };
        let (path, value) = parse_override(o).map_err(bad)?;
        set_path(&mut table, &path, value).map_err(bad)?;
        origins.push((key_string(&path), PathBuf::from("--set")));
    }
    for (path, kind) in default_kinds() {
        let mut t = Some(&mut table);
        for p in path {
            t = t.and_then(|t| t.get_mut(p)).and_then(toml::Value::as_table_mut);
        }
        if let Some(t) = t {
            t.entry("kind").or_insert_with(|| toml::Value::String(kind.clone()));
        }
    }
    Ok((table, origins))
}

/// The overlay or `--set` that last set `key` (or a table holding it, or a key inside it).
pub(super) fn origin<'a>(origins: &'a [(String, PathBuf)], key: &str) -> Option<&'a Path> {
    last_set(origins, key).map(|i| origins[i].1.as_path())
}

/// Which of `origins` last set `key` (None: the file's own value); later layers are higher.
pub(super) fn last_set(origins: &[(String, PathBuf)], key: &str) -> Option<usize> {
    origins.iter().rposition(|(k, _)| key_covers(k, key) || key_covers(key, k))
}

/// Whether key `a` is `b` or holds it (`tracker` holds `tracker.r`, not `tracker.roi`).
fn key_covers(a: &str, b: &str) -> bool {
    b.strip_prefix(a)
        .is_some_and(|rest| rest.is_empty() || rest.starts_with('.') || rest.starts_with('['))
}
