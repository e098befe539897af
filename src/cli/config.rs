//! Configuration files under the command line.
//!
//! A config file is a flat TOML (`.toml`) or JSON (`.json`) table whose keys are the long
//! option names without the leading dashes, for the global options and for the chosen
//! benchmark:
//!
//! ```toml
//! output = "runs/q2"
//! rho-f = 1.0
//! viscosity = 1e-3
//! element = "q2"
//! no-vtu = true
//! ```
//!
//! The merge is generic over the options struct `T` (clap derive + serde with kebab-case
//! names): `T` parsed from the command line is serialized to a JSON map, every file key that
//! names a field *not given on the command line* replaces that field's value, and the map is
//! deserialized back into `T`, so the file goes through exactly the types and enums that the
//! command line uses. Whether an option came from the command line is asked from clap
//! ([`clap::parser::ValueSource::CommandLine`]); the clap id of a field is its name, i.e. the
//! key with `-` replaced by `_`.

use std::path::Path;

use clap::parser::ValueSource;
use clap::ArgMatches;
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Value};

use eulerfsi::error::{Error, Result};

/// Reads a config file into a JSON map, choosing the format by the extension.
///
/// # Errors
/// [`Error::Config`] naming the file if it cannot be read, has another extension than `.toml`
/// or `.json`, is malformed, or is not a table.
pub fn load(path: &Path) -> Result<Map<String, Value>> {
    let name = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Config(format!("cannot read config file `{name}`: {e}")))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let value: Value = match ext.as_deref() {
        Some("toml") => {
            let table: toml::Table = toml::from_str(&text).map_err(|e| {
                Error::Config(format!("config file `{name}` is not valid TOML: {e}"))
            })?;
            serde_json::to_value(table).map_err(|e| {
                Error::Config(format!("config file `{name}`: unsupported value: {e}"))
            })?
        }
        Some("json") => serde_json::from_str(&text)
            .map_err(|e| Error::Config(format!("config file `{name}` is not valid JSON: {e}")))?,
        _ => {
            return Err(Error::Config(format!(
                "config file `{name}`: unknown format, the name must end in .toml or .json"
            )))
        }
    };
    match value {
        Value::Object(map) => Ok(map),
        other => Err(Error::Config(format!(
            "config file `{name}` must be a table of `key = value` pairs, got `{other}`"
        ))),
    }
}

/// The config keys of an options struct: the keys of its serialization.
///
/// # Errors
/// Only if `T` does not serialize to a map (a bug).
pub fn keys<T: Serialize>(args: &T) -> Result<Vec<String>> {
    match serde_json::to_value(args) {
        Ok(Value::Object(m)) => Ok(m.keys().cloned().collect()),
        _ => Err(Error::Config(
            "internal: the options do not serialize to a map".into(),
        )),
    }
}

/// Overlays `file` under the command line: every key of `file` that is a field of `T` is
/// removed from `file` and, unless the option was given on the command line (in any of
/// `matches`), replaces the field's value.
///
/// # Errors
/// [`Error::Config`] naming the file and the key if a value has the wrong type or is not one
/// of the accepted values.
pub fn overlay<T: Serialize + DeserializeOwned>(
    args: &T,
    matches: &[&ArgMatches],
    file: &mut Map<String, Value>,
    path: &Path,
) -> Result<T> {
    let bad = |key: &str, e: serde_json::Error| {
        Error::Config(format!(
            "config file `{}`, key `{key}`: {e}",
            path.display()
        ))
    };
    let mut map = match serde_json::to_value(args) {
        Ok(Value::Object(m)) => m,
        _ => return Err(Error::Config("internal: options are not a map".into())),
    };
    for key in keys(args)? {
        let Some(value) = file.remove(&key) else {
            continue;
        };
        if is_on_command_line(matches, &key) {
            continue;
        }
        let mut trial = map.clone();
        trial.insert(key.clone(), value);
        serde_json::from_value::<T>(Value::Object(trial.clone())).map_err(|e| bad(&key, e))?;
        map = trial;
    }
    serde_json::from_value(Value::Object(map)).map_err(|e| bad("?", e))
}

/// Whether the option with config key `key` was typed on the command line.
pub fn is_on_command_line(matches: &[&ArgMatches], key: &str) -> bool {
    let id = key.replace('-', "_");
    matches.iter().any(|m| {
        m.ids().any(|i| i.as_str() == id) && m.value_source(&id) == Some(ValueSource::CommandLine)
    })
}

/// Errors on the first key left in `file` (i.e. not consumed by [`overlay`]).
///
/// # Errors
/// [`Error::Config`] naming the key, the file and the accepted keys.
pub fn reject_unknown(file: &Map<String, Value>, path: &Path, known: &[String]) -> Result<()> {
    match file.keys().next() {
        None => Ok(()),
        Some(key) => Err(Error::Config(format!(
            "config file `{}`: unknown key `{key}`; known keys: {}",
            path.display(),
            known.join(", ")
        ))),
    }
}
