//! The sweep's parameters (`KEY=LO..HI`, `log:`, `int:`), its cost's weights and its scenario
//! globs, as the command line gives them.
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Scale {
    Linear,
    Log,
    Integer,
}

#[derive(Clone, Debug)]
pub(super) struct Param {
    pub(super) key: String,
    pub(super) path: sim::scenario::KeyPath,
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) scale: Scale,
}

impl Param {
    /// `KEY=LO..HI`, `KEY=log:LO..HI` or `KEY=int:LO..HI`.
    pub(super) fn parse(s: &str) -> Result<Param, String> {
        let (key, range) = s.split_once('=').ok_or_else(|| {
            format!("--param `{s}`: expected KEY=LO..HI, KEY=log:LO..HI or KEY=int:LO..HI")
        })?;
        let (scale, range) = match range.split_once(':') {
            Some(("log", r)) => (Scale::Log, r),
            Some(("int", r)) => (Scale::Integer, r),
            Some((other, _)) => {
                return Err(format!(
                    "--param `{s}`: unknown scale `{other}` (expected log: or int:)"
                ));
            }
            None => (Scale::Linear, range),
        };
        let (lo, hi) = range
            .split_once("..")
            .ok_or_else(|| format!("--param `{s}`: expected a range LO..HI"))?;
        let num = |v: &str| {
            v.trim().parse::<f64>().map_err(|_| format!("--param `{s}`: `{v}` is not a number"))
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!("--param `{s}`: expected LO < HI"));
        }
        if matches!(scale, Scale::Log) && lo <= 0.0 {
            return Err(format!("--param `{s}`: a log range needs LO > 0"));
        }
        if matches!(scale, Scale::Integer) && (lo.fract() != 0.0 || hi.fract() != 0.0) {
            return Err(format!(
                "--param `{s}`: an int range needs whole-number bounds, e.g. int:2..5"
            ));
        }
        let path = sim::scenario::parse_key(key.trim()).map_err(|e| format!("--param {e}"))?;
        Ok(Param { key: key.trim().to_string(), path, lo, hi, scale })
    }

    /// The value at a fraction u ∈ [0, 1) of the range.
    pub(super) fn at(&self, u: f64) -> f64 {
        match self.scale {
            Scale::Linear => self.lo + u * (self.hi - self.lo),
            Scale::Log => (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp(),
            Scale::Integer => (self.lo + u * (self.hi - self.lo + 1.0)).floor().min(self.hi),
        }
    }

    pub(super) fn setting(&self, v: f64) -> String {
        match self.scale {
            Scale::Integer => format!("{}={}", self.key, v as i64),
            _ => format!("{}={v:e}", self.key),
        }
    }
}

pub(super) fn parse_weights(ws: &[String]) -> Result<Vec<(String, f64)>, String> {
    if ws.is_empty() {
        return Ok(vec![("tracker.rmse_3d_m".into(), 1.0)]);
    }
    ws.iter()
        .map(|w| {
            let (k, v) = w
                .split_once('=')
                .ok_or_else(|| format!("--weight `{w}`: expected SCORE_KEY=WEIGHT"))?;
            let v: f64 =
                v.trim().parse().map_err(|_| format!("--weight `{w}`: `{v}` is not a number"))?;
            if !v.is_finite() || v < 0.0 {
                return Err(format!("--weight `{w}`: expected a non-negative weight"));
            }
            Ok((k.trim().to_string(), v))
        })
        .collect()
}

/// The scenario files a glob names, sorted.
pub(super) fn expand(globs: &[String]) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    for g in globs {
        let matched: Vec<PathBuf> = glob::glob(g)
            .map_err(|e| format!("--scenarios `{g}`: {e}"))?
            .filter_map(Result::ok)
            .filter(|p| p.is_file())
            .collect();
        if matched.is_empty() {
            return Err(format!("--scenarios `{g}`: no scenario file matches"));
        }
        files.extend(matched);
    }
    files.sort();
    files.dedup();
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_and_map_onto_their_scale() {
        let p = Param::parse("tracker.r=log:0.01..1").unwrap();
        assert!((p.at(0.5) - 0.1).abs() < 1e-12);
        let i = Param::parse("tracker.max_failures=int:10..20").unwrap();
        assert_eq!((i.at(0.0), i.at(0.9999)), (10.0, 20.0));
        assert!(
            Param::parse("tracker.r=1..0").is_err()
                && Param::parse("tracker.r=log:0..1").is_err()
                && Param::parse("tracker.r").is_err()
        );
        let e = Param::parse("tracker.max_failures=int:1.5..3").unwrap_err();
        assert!(e.contains("whole-number"), "{e}");
        assert!(Param::parse("tracker..r=0..1").is_err());
    }
}
