//! A config document (TOML or JSON text) to a validated [`Config`], as `avservo.load_config` reads
//! a TOML file: the keys given are merged onto the preset named by a top-level `preset` key
//! (default "default"), so a document may hold only what differs, or a complete config. The merge
//! and its messages follow python/avservo/config.py (`_merge`); the types and ranges are then
//! checked by the core (`Config::from_json`), with the core's messages. Errors are the message
//! texts: the merge's as Python words them, the core's as the core does.

use avservo::Config;
use serde_json::{Map, Value};

/// The syntax of a document.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// JSON if the first non-blank character is `{`, else TOML
    Auto,
    Json,
    Toml,
}

/// Parses, merges onto the preset and validates `text`.
pub fn parse(text: &str, format: Format) -> Result<Config, String> {
    let fmt = match format {
        Format::Auto if text.trim_start().starts_with('{') => Format::Json,
        Format::Auto => Format::Toml,
        f => f,
    };
    let doc = match fmt {
        Format::Json => serde_json::from_str::<Value>(text).map_err(|e| avservo::AvError::Parse(e.to_string()).to_string())?,
        _ => {
            let t: toml::Table = toml::from_str(text).map_err(|e| format!("invalid TOML: {}", e.message().trim_end()))?;
            from_toml(&toml::Value::Table(t), "")?
        }
    };
    let Value::Object(mut doc) = doc else {
        return Err("invalid config: a config document is a table (TOML) or an object (JSON)".into());
    };
    let name = match doc.remove("preset") {
        None => "default".to_string(),
        Some(Value::String(s)) => s,
        Some(v) => return Err(format!("unknown preset {v}; valid presets: {}", avservo::config::PRESETS.join(", "))),
    };
    if !avservo::config::PRESETS.contains(&name.as_str()) {
        return Err(format!("unknown preset '{name}'; valid presets: {}", avservo::config::PRESETS.join(", ")));
    }
    let base: Value = serde_json::from_str(&Config::preset(&name).map_err(|e| e.to_string())?.to_json()).expect("a preset serializes to an object");
    let Value::Object(base) = base else { unreachable!("a preset is an object") };
    let merged = merge(base, doc, "")?;
    // the document the core parses is this one, not the user's: its line and column say nothing
    Config::from_json(&Value::Object(merged).to_string()).map_err(|e| strip_position(&e.to_string()).to_string())
}

/// `msg` without serde_json's trailing " at line L column C".
fn strip_position(msg: &str) -> &str {
    match msg.rfind(" at line ") {
        Some(i) if msg[i + 9..].split_once(" column ").is_some_and(|(l, c)| l.parse::<u64>().is_ok() && c.parse::<u64>().is_ok()) => &msg[..i],
        _ => msg,
    }
}

/// TOML to JSON values; a non-finite float is refused by its path, as `Config.to_json` does.
fn from_toml(v: &toml::Value, path: &str) -> Result<Value, String> {
    Ok(match v {
        toml::Value::String(s) => Value::String(s.clone()),
        toml::Value::Integer(i) => Value::from(*i),
        toml::Value::Float(x) => match serde_json::Number::from_f64(*x) {
            Some(n) => Value::Number(n),
            None => {
                let shown = if x.is_nan() { "nan".to_string() } else { format!("{x}") };
                return Err(format!("{path} = {shown}: must be finite"));
            }
        },
        toml::Value::Boolean(b) => Value::Bool(*b),
        toml::Value::Datetime(d) => Value::String(d.to_string()),
        toml::Value::Array(a) => Value::Array(a.iter().enumerate().map(|(i, x)| from_toml(x, &format!("{path}[{i}]"))).collect::<Result<_, _>>()?),
        toml::Value::Table(t) => Value::Object(
            t.iter()
                .map(|(k, x)| from_toml(x, &if path.is_empty() { k.clone() } else { format!("{path}.{k}") }).map(|x| (k.clone(), x)))
                .collect::<Result<_, _>>()?,
        ),
    })
}

/// `over` merged onto `base` (python/avservo/config.py `_merge`): unknown keys refused with the
/// keys valid there, `name[i]` sets one entry of a vector, a `reference` of another kind replaces
/// the preset's, "auto" (the TOML spelling of None) clears an optional vector.
fn merge(mut out: Map<String, Value>, over: Map<String, Value>, path: &str) -> Result<Map<String, Value>, String> {
    for (k, v) in over {
        let here = format!("{path}{k}");
        if let Some((name, i)) = indexed(&k) {
            if let Some(cur) = out.get_mut(name) {
                let Value::Array(items) = cur else {
                    let what = if cur.is_null() { "auto".to_string() } else { json_type(cur).to_string() };
                    return Err(format!("{here}: {path}{name} is {what}, not a vector; set {path}{name} whole"));
                };
                if i >= items.len() {
                    return Err(format!("{here}: index out of range; {path}{name} has {} entries", items.len()));
                }
                items[i] = v;
                continue;
            }
        }
        let Some(cur) = out.get_mut(&k) else {
            let mut keys: Vec<&str> = out.keys().map(String::as_str).collect();
            keys.sort_unstable();
            return Err(format!("unknown config key '{here}'; valid keys here: {}", keys.join(", ")));
        };
        *cur = match (v, std::mem::take(cur)) {
            (Value::Object(v), Value::Object(base)) => {
                if k == "reference" && v.contains_key("kind") && v.get("kind") != base.get("kind") {
                    Value::Object(v)
                } else {
                    Value::Object(merge(base, v, &format!("{here}."))?)
                }
            }
            (Value::String(s), Value::Null | Value::Array(_)) if s == "auto" => Value::Null,
            (Value::Array(v), Value::Array(base)) if v.len() != base.len() && base.iter().all(Value::is_number) => {
                // a fixed-length vector (the preset's length), worded as pydantic's check is
                return Err(format!("{here}: Value error, expected {} items, got {} (got {})", base.len(), v.len(), py_repr(&Value::Array(v))));
            }
            (v, _) => v,
        };
    }
    Ok(out)
}

/// A JSON value as Python's repr prints the parsed value (numbers, strings, lists).
fn py_repr(v: &Value) -> String {
    match v {
        Value::Array(a) => format!("[{}]", a.iter().map(py_repr).collect::<Vec<_>>().join(", ")),
        Value::String(s) => format!("'{s}'"),
        Value::Bool(b) => if *b { "True" } else { "False" }.into(),
        Value::Null => "None".into(),
        other => other.to_string(),
    }
}

/// "q[1]" -> ("q", 1).
fn indexed(k: &str) -> Option<(&str, usize)> {
    let (name, rest) = k.split_once('[')?;
    let i = rest.strip_suffix(']')?.parse().ok()?;
    let ok = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_') && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    ok.then_some((name, i))
}

/// The Python type name of a JSON value, as `_merge` names it.
fn json_type(v: &Value) -> &'static str {
    match v {
        Value::Null => "NoneType",
        Value::Bool(_) => "bool",
        Value::Number(n) if n.is_f64() => "float",
        Value::Number(_) => "int",
        Value::String(_) => "str",
        Value::Array(_) => "list",
        Value::Object(_) => "dict",
    }
}
