//! Configuration files and `--set key=value` overrides, shared by every algorithm's
//! config struct (any `Serialize + DeserializeOwned` type).

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Reads a config file (`.json`, else TOML); keys it does not set take the type's serde
/// defaults. Errors name the file.
pub fn read_config_file<T: DeserializeOwned>(path: &std::path::Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    } else {
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// Applies `key=value` overrides to `cfg` (dotted keys reach nested fields, e.g.
/// `augmentation.lambda0=0.5`). Values are JSON when they parse as JSON (numbers,
/// booleans, lists), strings otherwise. Setting a `kind` replaces the whole tagged
/// object, e.g. `augmentation.kind=none`. Unknown keys are refused with the known ones.
pub fn apply_overrides<T: Serialize + DeserializeOwned>(
    cfg: &T,
    overrides: &[String],
) -> Result<T, String> {
    let mut v = serde_json::to_value(cfg).expect("config serialises");
    for o in overrides {
        let (key, value) = o
            .split_once('=')
            .ok_or_else(|| format!("--set '{o}': expected key=value"))?;
        let parsed: serde_json::Value = serde_json::from_str(value)
            .unwrap_or_else(|_| serde_json::Value::String(value.to_string()));
        let parts: Vec<&str> = key.split('.').collect();
        set_path(&mut v, &parts, parsed).map_err(|m| format!("--set '{o}': {m}"))?;
        if parts.last() == Some(&"kind") {
            // A new variant starts with its defaults, so later overrides can name its
            // fields (`augmentation.kind=mixup`, then `augmentation.extra=32`). Variants
            // with required fields stay bare until those are set.
            if let Ok(filled) = serde_json::from_value::<T>(v.clone()) {
                v = serde_json::to_value(filled).expect("config serialises");
            }
        }
    }
    serde_json::from_value(v).map_err(|e| format!("--set: {e}"))
}

fn set_path(
    node: &mut serde_json::Value,
    parts: &[&str],
    value: serde_json::Value,
) -> Result<(), String> {
    let obj = node
        .as_object_mut()
        .ok_or_else(|| "not a section".to_string())?;
    let (first, rest) = parts.split_first().ok_or_else(|| "empty key".to_string())?;
    // In a tagged object (an enum variant) any field may be named: a variant just chosen
    // may not list its fields yet, and deserialising the result rejects unknown ones.
    let variant_field = rest.is_empty() && obj.contains_key("kind");
    if !obj.contains_key(*first) && !variant_field {
        return Err(format!(
            "unknown key '{first}' (known here: {})",
            obj.keys().cloned().collect::<Vec<_>>().join(", ")
        ));
    }
    if rest.is_empty() {
        if *first == "kind" {
            // A new variant of a tagged enum: drop the old variant's fields.
            obj.clear();
        }
        obj.insert(first.to_string(), value);
        Ok(())
    } else {
        set_path(obj.get_mut(*first).expect("checked"), rest, value)
            .map_err(|e| format!("{first}.{e}"))
    }
}
