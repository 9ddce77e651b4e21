//! Seeded mutations of TOML files, for the property tests of the loaders (tests/loaders.rs,
//! src/track/topics.rs).
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn hostile(rng: &mut ChaCha8Rng) -> toml::Value {
    use toml::Value::*;
    match rng.random_range(0..14) {
        0 => Float(f64::NAN),
        1 => Float(f64::INFINITY),
        2 => Float(f64::NEG_INFINITY),
        3 => Float(1e308),
        4 => Float(-1e308),
        5 => Integer(0),
        6 => Integer(-1),
        7 => Integer(i64::MAX),
        8 => String(std::string::String::new()),
        9 => String("x".repeat(rng.random_range(1..5000))),
        10 => Boolean(true),
        11 => Array(vec![]),
        12 => Table(toml::Table::new()),
        _ => Array(vec![Array(vec![Float(1e308), Float(f64::NAN)])]),
    }
}

/// Every key path of the table, tables included.
fn keys(t: &toml::Table, at: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    for (k, v) in t {
        at.push(k.clone());
        out.push(at.clone());
        if let toml::Value::Table(inner) = v {
            keys(inner, at, out);
        }
        at.pop();
    }
}

fn table_at<'a>(t: &'a mut toml::Table, path: &[String]) -> &'a mut toml::Table {
    path.iter().fold(t, |t, k| t.get_mut(k).and_then(toml::Value::as_table_mut).unwrap())
}

/// One mutation of a TOML file (a value of another type, NaN, ±inf or huge; a key removed, an
/// unknown one added, another `kind`; the text cut short or corrupted), drawn from `seed`.
pub fn mutate(mut table: toml::Table, seed: u64) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut all = Vec::new();
    keys(&table, &mut Vec::new(), &mut all);
    let pick = all[rng.random_range(0..all.len())].clone();
    let (last, parent) = pick.split_last().unwrap();
    let kind = rng.random_range(0..7);
    match kind {
        0 | 1 => {
            table_at(&mut table, parent).insert(last.clone(), hostile(&mut rng));
        }
        2 => {
            table_at(&mut table, parent).remove(last);
        }
        3 => {
            table_at(&mut table, parent).insert("unknown_key".into(), hostile(&mut rng));
        }
        4 => {
            let kinds = ["hover", "circle", "replay", "handheld", "ugv", "learned", "oracle", "x"];
            let k = kinds[rng.random_range(0..kinds.len())];
            table_at(&mut table, parent).insert("kind".into(), toml::Value::String(k.into()));
        }
        _ => {}
    }
    let mut text = toml::to_string(&table).unwrap_or_default();
    match kind {
        5 if !text.is_empty() => {
            let mut cut = rng.random_range(0..text.len());
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text.truncate(cut);
        }
        6 => {
            let at = rng.random_range(0..=text.len());
            let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
            let junk = ["\"", "[", "]]", "=", "\u{0}", "\u{feff}", "= =", "\n[[x]]\n", "1e99999"];
            text.insert_str(at, junk[rng.random_range(0..junk.len())]);
        }
        _ => {}
    }
    text
}
