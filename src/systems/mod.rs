//! The systems the method is applied to, each an instance of the generic
//! core ([`crate::core`], [`crate::learn`]): what genuinely differs per system
//! (its dynamics and closed-form rows, its scenario file, its figures) lives
//! in its module.
//!
//! - [`unicycle`]: the robot among disk obstacles (paper §V-A, Tables I–II,
//!   Figs. 4–7), scenarios `robot-regular` and `robot-irregular`;
//! - [`car`]: overtaking a moving car on a two-lane road (paper §V-B, Fig. 8),
//!   scenario `overtaking`;
//! - [`acc`]: adaptive cruise control (Ames et al., CDC 2014), written only
//!   against the public API as the worked example of bringing one's own
//!   system, scenario `acc`.
//!
//! Each implements [`crate::scenario::SystemScenario`] and has a row
//! ([`crate::scenario::SystemEntry`]) in the registry [`SYSTEMS`], which lives
//! here because it names them. Scenario files are TOML; this module finds
//! them (built-in name or path), tells which system a file is for and parses
//! it ([`load`], [`from_toml`]), with errors that name the field.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::scenario::{AppError, Implied, ScenarioError, SystemEntry, SystemScenario};

pub mod acc;
pub mod car;
pub mod expr;
pub mod unicycle;

/// The registry: every system kind, in the order messages list them.
pub const SYSTEMS: &[&SystemEntry] = &[
    &unicycle::system::ENTRY,
    &car::system::ENTRY,
    &acc::system::ENTRY,
    &expr::system::ENTRY,
];

/// Loads a built-in scenario by name or a TOML file by path.
pub fn load(name_or_path: &str) -> Result<Box<dyn SystemScenario>, AppError> {
    let (text, name, entry) = scenario_source(name_or_path)?;
    (entry.parse)(&text, &name)
}

/// Parses scenario TOML of any system (`source_name` names it in errors).
pub fn from_toml(text: &str, source_name: &str) -> Result<Box<dyn SystemScenario>, AppError> {
    (system_of(text, source_name)?.parse)(text, source_name)
}

/// The registry row of system `key`.
pub fn entry(key: &str) -> Option<&'static SystemEntry> {
    SYSTEMS.iter().copied().find(|e| e.key == key)
}

/// The `features` list of a model file's JSON (empty when it has none).
pub fn model_file_features(value: &serde_json::Value) -> Vec<String> {
    value
        .get("features")
        .and_then(|f| serde_json::from_value(f.clone()).ok())
        .unwrap_or_default()
}

/// The system the model file `model` (its JSON) belongs to.
pub fn model_system(model: &serde_json::Value) -> Option<&'static SystemEntry> {
    SYSTEMS.iter().copied().find(|e| (e.owns_model)(model))
}

/// The system of the model file `text` (by its features), if any.
pub fn model_text_system(text: &str) -> Option<&'static SystemEntry> {
    serde_json::from_str::<serde_json::Value>(text)
        .ok()
        .and_then(|v| model_system(&v))
}

/// A scenario that ships with the crate.
#[derive(Clone, Copy, Debug)]
pub struct Builtin {
    /// Its name on the command line.
    pub name: &'static str,
    /// Its system's key.
    pub system: &'static str,
    /// The TOML text.
    pub toml: &'static str,
}

/// The scenarios that ship with the crate.
pub const BUILTIN: &[Builtin] = &[
    Builtin {
        name: "robot-regular",
        system: "unicycle",
        toml: include_str!("../../scenarios/robot-regular.toml"),
    },
    Builtin {
        name: "robot-irregular",
        system: "unicycle",
        toml: include_str!("../../scenarios/robot-irregular.toml"),
    },
    Builtin {
        name: "overtaking",
        system: "car",
        toml: include_str!("../../scenarios/overtaking.toml"),
    },
    Builtin {
        name: "acc",
        system: "acc",
        toml: include_str!("../../scenarios/acc.toml"),
    },
];

/// The built-in names, comma-separated.
pub fn builtin_names() -> String {
    BUILTIN
        .iter()
        .map(|b| b.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Levenshtein distance, for "did you mean".
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let cost = usize::from(ca != *cb);
            cur[j + 1] = (prev[j] + cost).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The built-in name closest to `name`, if it is close enough to be a typo.
pub fn closest_builtin(name: &str) -> Option<&'static str> {
    BUILTIN
        .iter()
        .map(|b| (edit_distance(name, b.name), b.name))
        .filter(|(d, n)| *d <= (n.len() / 2).max(2) || n.contains(name) || name.contains(n))
        .min_by_key(|(d, _)| *d)
        .map(|(_, n)| n)
}

/// A scenario's text, the name to report in errors, and its system: a
/// built-in by name, or a TOML file by path (its system from the top-level
/// `system` key, else the row a top-level table implies, `car` for `[road]`,
/// else `unicycle`).
pub fn scenario_source(
    name_or_path: &str,
) -> Result<(String, String, &'static SystemEntry), ScenarioError> {
    if let Some(b) = BUILTIN.iter().find(|b| b.name == name_or_path) {
        let text = b.toml.to_owned();
        return Ok((text, b.name.to_owned(), system_of(b.toml, b.name)?));
    }
    let text = std::fs::read_to_string(name_or_path).map_err(|e| ScenarioError::Unknown {
        name: name_or_path.to_owned(),
        builtins: builtin_names(),
        reason: e.to_string(),
        suggestion: closest_builtin(name_or_path)
            .map(|n| format!("; did you mean `{n}`?"))
            .unwrap_or_default(),
    })?;
    let kind = system_of(&text, name_or_path)?;
    Ok((text, name_or_path.to_owned(), kind))
}

/// The system a scenario text is for.
pub fn system_of(text: &str, source_name: &str) -> Result<&'static SystemEntry, ScenarioError> {
    let value: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        source_name: source_name.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    })?;
    let keys: Vec<String> = SYSTEMS.iter().map(|e| format!("{:?}", e.key)).collect();
    let invalid = |value: String, expected: String| ScenarioError::Invalid {
        source_name: source_name.to_owned(),
        field: "system".into(),
        value,
        expected,
    };
    match value.get("system") {
        Some(toml::Value::String(s)) => {
            entry(s).ok_or_else(|| invalid(format!("{s:?}"), format!("one of {}", keys.join(", "))))
        }
        Some(other) => Err(invalid(
            other.to_string(),
            format!("a string: {}", or_list(&keys)),
        )),
        None => SYSTEMS
            .iter()
            .copied()
            .find(|e| matches!(e.implied, Implied::ByTable(t) if value.contains_key(t)))
            .or_else(|| {
                SYSTEMS
                    .iter()
                    .copied()
                    .find(|e| e.implied == Implied::Otherwise)
            })
            .ok_or_else(|| invalid("absent".into(), format!("one of {}", keys.join(", ")))),
    }
}

/// `a, b or c`.
fn or_list(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [rest @ .., last] => format!("{} or {last}", rest.join(", ")),
    }
}

/// Loads the text of a scenario of system `expected` (a registry key).
pub fn scenario_text(
    name_or_path: &str,
    expected: &'static str,
) -> Result<(String, String), ScenarioError> {
    let (text, name, kind) = scenario_source(name_or_path)?;
    if kind.key != expected {
        return Err(ScenarioError::WrongSystem {
            source_name: name,
            found: kind.key,
            expected,
        });
    }
    Ok((text, name))
}

/// Parses TOML into `T`, naming `source_name` and the line in errors.
///
/// A top-level `system` key, if present, is blanked first (it only says which
/// system the file is for), keeping the line numbers. After parsing, every
/// array of the file is checked to have the length `T` holds, so a trailing
/// extra coordinate (`at = [1, 2, 3]` for a point) is an error naming the field,
/// not silently dropped.
pub fn parse_toml<T: DeserializeOwned + Serialize>(
    text: &str,
    source_name: &str,
) -> Result<T, ScenarioError> {
    let parse_err = |e: toml::de::Error| ScenarioError::Parse {
        source_name: source_name.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    };
    let mut top_level = true;
    let blanked: Vec<&str> = text
        .lines()
        .map(|line| {
            let trimmed = line.trim_start();
            top_level &= !trimmed.starts_with('[');
            let is_system = trimmed
                .strip_prefix("system")
                .is_some_and(|rest| rest.trim_start().starts_with('='));
            if top_level && is_system { "" } else { line }
        })
        .collect();
    let text = blanked.join("\n");
    let value: toml::Value = toml::from_str(&text).map_err(parse_err)?;
    let parsed: T = toml::from_str(&text).map_err(parse_err)?;
    if let Ok(back) = toml::Value::try_from(&parsed) {
        check_lengths(&value, &back, "", source_name)?;
    }
    Ok(parsed)
}

/// Every array of `given` has the length of the array at the same place in
/// `held` (what the parsed scenario kept).
fn check_lengths(
    given: &toml::Value,
    held: &toml::Value,
    path: &str,
    source_name: &str,
) -> Result<(), ScenarioError> {
    let join = |key: &str| {
        if path.is_empty() {
            key.to_owned()
        } else {
            format!("{path}.{key}")
        }
    };
    match (given, held) {
        (toml::Value::Table(g), toml::Value::Table(h)) => {
            for (key, gv) in g {
                if let Some(hv) = h.get(key) {
                    check_lengths(gv, hv, &join(key), source_name)?;
                }
            }
        }
        (toml::Value::Array(g), toml::Value::Array(h)) => {
            if g.len() != h.len() {
                return Err(ScenarioError::Invalid {
                    source_name: source_name.to_owned(),
                    field: path.to_owned(),
                    value: format!("{} entries", g.len()),
                    expected: format!("exactly {} entries", h.len()),
                });
            }
            for (k, (gv, hv)) in g.iter().zip(h).enumerate() {
                check_lengths(gv, hv, &format!("{path}[{k}]"), source_name)?;
            }
        }
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every system refuses a step so short that the run would not fit in
    /// memory, naming `t_f` (before, `dt = 1e-12` aborted the car, ACC and
    /// expression systems on allocation).
    #[test]
    fn every_system_bounds_its_steps() {
        let shipped = [
            BUILTIN.iter().map(|b| (b.name, b.toml)).collect::<Vec<_>>(),
            vec![
                (
                    "double_integrator",
                    include_str!("../../scenarios/double_integrator.toml"),
                ),
                (
                    "planar_quadrotor",
                    include_str!("../../scenarios/planar_quadrotor.toml"),
                ),
            ],
        ]
        .concat();
        for (name, text) in shipped {
            assert!(from_toml(text, name).is_ok(), "{name}");
            let short: String = text
                .lines()
                .map(|l| {
                    if l.starts_with("dt =") {
                        "dt = 1e-12".to_owned()
                    } else {
                        l.to_owned()
                    }
                })
                .collect::<Vec<_>>()
                .join("\n");
            assert_ne!(short, text, "{name} has no top-level dt line");
            let err = from_toml(&short, name).err().map(|e| e.to_string());
            let err = err.unwrap_or_default();
            assert!(
                err.contains("`t_f`") && err.contains("1e7 steps"),
                "{name}: {err}"
            );
        }
    }

    #[test]
    fn unknown_names_list_every_builtin_and_suggest_the_closest() {
        let err = scenario_source("robot-regualr").unwrap_err().to_string();
        for b in BUILTIN {
            assert!(err.contains(b.name), "{err}");
        }
        assert!(err.contains("did you mean `robot-regular`?"), "{err}");
        assert_eq!(closest_builtin("overtake"), Some("overtaking"));
        assert_eq!(closest_builtin("completely-different-name"), None);
    }

    /// A point with a third coordinate is an error naming the field, and the
    /// line numbers of errors survive the `system` key.
    #[test]
    fn array_lengths_are_checked() {
        #[derive(serde::Deserialize, serde::Serialize)]
        #[serde(deny_unknown_fields)]
        struct P {
            at: [f64; 2],
            inner: Vec<Q>,
        }
        #[derive(serde::Deserialize, serde::Serialize)]
        struct Q {
            x: [f64; 1],
        }
        assert!(parse_toml::<P>("at = [1.0, 2.0]\n[[inner]]\nx = [1.0]\n", "x").is_ok());
        let err = parse_toml::<P>("at = [1.0, 2.0, 3.0]\ninner = []\n", "x")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("`at`") && err.contains("3 entries"), "{err}");
        let err = parse_toml::<P>("at = [1.0, 2.0]\n[[inner]]\nx = [1.0, 5.0]\n", "x")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("inner[0].x"), "{err}");
        let err = parse_toml::<P>("system = \"acc\"\nat = [1.0, 2.0]\nbogus = 1\n", "x")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("line 3") || err.contains("bogus"), "{err}");
    }

    #[test]
    fn system_is_read_from_the_file() {
        assert_eq!(system_of("name = \"x\"\n", "x").unwrap().key, "unicycle");
        assert_eq!(system_of("[road]\nlanes = 2\n", "x").unwrap().key, "car");
        assert_eq!(system_of("system = \"acc\"\n", "x").unwrap().key, "acc");
        let err = system_of("system = \"boat\"\n", "x")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("one of \"unicycle\", \"car\", \"acc\""),
            "{err}"
        );
        let err = system_of("system = 3\n", "x").unwrap_err().to_string();
        assert!(
            err.contains("a string: \"unicycle\", \"car\", \"acc\" or \"expr\""),
            "{err}"
        );
        for b in BUILTIN {
            assert_eq!(
                system_of(b.toml, b.name).unwrap().key,
                b.system,
                "{}",
                b.name
            );
        }
    }
}
