//! Scenario files: TOML text in and out (the `serde` feature).
//!
//! Reading merges the file over the defaults ([`Scenario::default`], `paper_tuned`'s) table
//! by table, so a missing key at any depth takes its default, then reads the whole strictly:
//! an unknown key, a value of the wrong type (a boolean for a number, a float for an
//! integer) or an unknown kind is an [`Error::Config`] naming the dotted path
//! (`"operator.intent.kind"`, `"ieaob_s.q[5]"`). Values are not checked here
//! ([`Scenario::validate`] does). Floats are written in their shortest exact form, so
//! writing and reading back gives the same scenario; `None` is written `false`.

use super::Scenario;
use crate::{Error, Result};

impl Scenario {
    /// Read a scenario from TOML text (see the module documentation).
    pub fn from_toml(text: &str) -> Result<Self> {
        let file: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            Error::config("scenario", "<text>", format!("not TOML: {}", e.message()))
        })?;
        Self::from_table(file)
    }

    /// Read a scenario from a TOML table (see the module documentation).
    pub fn from_table(file: toml::Table) -> Result<Self> {
        let mut full = defaults()?.clone();
        merge(&mut full, file);
        let shown = full.clone();
        let mut s: Scenario = serde_path_to_error::deserialize(full).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let reason = inner.message().to_string();
            // An unknown key is named with its table (the path holds it already but at
            // the top).
            let field = match unknown_key(&reason) {
                Some(key) if path == "." => key.to_string(),
                _ => path,
            };
            let value = lookup(&shown, &field).map_or_else(|| "?".to_string(), show);
            Error::config(field, value, reason)
        })?;
        // Not in the file: the delay observer ticks with the scenario.
        s.delay_observer.dt = s.dt;
        Ok(s)
    }

    /// The scenario as TOML text (every setting; `None` as `false`).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::numerical(format!("cannot write TOML: {e}")))
    }
}

/// [`Scenario::default`] as a table, serialized once.
fn defaults() -> Result<&'static toml::Table> {
    static DEFAULTS: std::sync::OnceLock<Option<toml::Table>> = std::sync::OnceLock::new();
    DEFAULTS
        .get_or_init(|| toml::Table::try_from(Scenario::default()).ok())
        .as_ref()
        .ok_or_else(|| Error::numerical("the defaults do not serialize"))
}

/// `file`'s values over `base`'s: tables merged key by key, anything else replaced.
fn merge(base: &mut toml::Table, file: toml::Table) {
    for (key, value) in file {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(f)) => merge(b, f),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// The key of serde's "unknown field `key`, expected ..." message.
fn unknown_key(reason: &str) -> Option<&str> {
    let rest = reason.strip_prefix("unknown field `")?;
    rest.split('`').next()
}

/// The value at the dotted path `path` (`a.b[2].c`) of `t`.
fn lookup<'a>(t: &'a toml::Table, path: &str) -> Option<&'a toml::Value> {
    let mut parts = path.split('.');
    let first = parts.next()?;
    let mut v = index(t.get(name_of(first))?, first)?;
    for part in parts {
        v = index(v.as_table()?.get(name_of(part))?, part)?;
    }
    Some(v)
}

fn name_of(part: &str) -> &str {
    part.split('[').next().unwrap_or(part)
}

/// `v` indexed by the `[i]` suffixes of `part`.
fn index<'a>(mut v: &'a toml::Value, part: &str) -> Option<&'a toml::Value> {
    for i in part.split('[').skip(1) {
        let i: usize = i.trim_end_matches(']').parse().ok()?;
        v = v.as_array()?.get(i)?;
    }
    Some(v)
}

/// A value as an error message shows it: a string bare, a table or a long array by size.
fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Table(_) => "<a table>".into(),
        toml::Value::Array(a) if a.len() > 8 => format!("<{} values>", a.len()),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(text: &str) -> String {
        match Scenario::from_toml(text) {
            Err(Error::Config { field, .. }) => field,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_file_is_a_change_of_the_defaults_and_round_trips() {
        assert_eq!(Scenario::from_toml("").unwrap(), Scenario::default());
        let s =
            Scenario::from_toml("name = \"p\"\n[wall]\nk_e = 4\n[ieaob_s]\nr = 1e-8\n").unwrap();
        let mut want = Scenario {
            name: "p".into(),
            ..Scenario::default()
        };
        want.wall.k_e = 4.0;
        want.ieaob_s.r = 1e-8;
        assert_eq!(s, want);
        for s in [
            Scenario::default(),
            Scenario::paper(3),
            Scenario::paper_tuned(2),
        ] {
            let text = s.to_toml().unwrap();
            assert_eq!(Scenario::from_toml(&text).unwrap(), s, "{text}");
        }
        // None is false, and false reads back as None; special floats survive.
        let s =
            Scenario::from_toml("[ieaob_s]\nlearn_gate = false\n[safety]\nt_max = inf\n").unwrap();
        assert_eq!(s.ieaob_s.learn_gate, None);
        assert_eq!(s.safety.t_max, f64::INFINITY);
        assert!(Scenario::paper(0)
            .to_toml()
            .unwrap()
            .contains("learn_gate = false"));
    }

    #[test]
    fn what_is_refused_names_its_path() {
        for (text, path) in [
            ("[wall]\nk_ee = 1.0\n", "wall.k_ee"),
            ("nme = 1\n", "nme"),
            ("[wall]\nk_e = true\n", "wall.k_e"),
            ("[gains]\nk_p = \"stiff\"\n", "gains.k_p"),
            (
                "[operator.intent]\nkind = \"square\"\n",
                "operator.intent.kind",
            ),
            ("[ieaob_s]\nq = [1, 2, 3]\n", "ieaob_s.q"),
            ("[ieaob_s]\nq = [1, 2, 3, 4, 5, true]\n", "ieaob_s.q[5]"),
            ("seed = -1\n", "seed"),
            ("[vim]\nsubsteps = 1.5\n", "vim.substeps"),
            ("wall = 3\n", "wall"),
            ("[ieaob_s]\nlearn_gate = true\n", "ieaob_s.learn_gate"),
            ("a = [[[", "scenario"),
        ] {
            assert_eq!(field(text), path, "{text:?}");
        }
        match Scenario::from_toml("[wall]\nk_e = true\n") {
            Err(Error::Config { value, reason, .. }) => {
                assert_eq!(value, "true");
                assert!(reason.contains("boolean"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
    }
}
