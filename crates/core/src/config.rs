//! Configuration files and `--set key=value` overrides, shared by every algorithm's
//! config struct (any `Serialize + DeserializeOwned` type), and the [`RunConfig`] trait
//! that gives each of them presets, files and overrides from one implementation.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// A bad preset name, config file, override or value; every message names the file or the
/// key. Callers match the case: a value out of its range is [`ConfigError::BadValue`] with
/// its key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// `key`'s value is out of its range (`message` names the key, the value and the range).
    #[error("{message}")]
    BadValue {
        /// The configuration key.
        key: String,
        /// The whole message.
        message: String,
    },
    /// A configuration file that cannot be read or parsed (the message names it).
    #[error("{0}")]
    File(String),
    /// A `--set key=value` override that does not apply (the message names it).
    #[error("{0}")]
    Override(String),
    /// A preset name the method does not have.
    #[error("unknown preset '{name}' (expected {expected})")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The presets there are, in words.
        expected: String,
    },
    /// A configuration too large for the memory available (the message names the keys).
    #[error("{0}")]
    TooLarge(String),
}

impl ConfigError {
    /// The key of a [`ConfigError::BadValue`].
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::BadValue { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// An algorithm's configuration: named presets, a config file, `key=value` overrides and
/// range checks. An implementation names its presets and checks; loading, overriding and
/// the error messages are shared, so every algorithm accepts the same inputs the same way.
pub trait RunConfig: Serialize + DeserializeOwned + Sized {
    /// The algorithm's error type; configuration errors become its `Config` variant.
    type Error: From<ConfigError>;

    /// The preset names [`RunConfig::named_preset`] knows, for error messages.
    const PRESETS: &'static [&'static str] = &["cpu", "paper"];

    /// The preset called `name`, if there is one.
    fn named_preset(name: &str) -> Option<Self>;

    /// Checks ranges that serde cannot; the error names the field and what was expected.
    fn validate(&self) -> Result<(), Self::Error>;

    /// The memory training this configuration takes on a task of `task`'s dimensions,
    /// part by part with the keys each grows with; [`crate::memory::Footprint::check`]
    /// refuses it by key before anything is allocated.
    fn footprint(&self, task: &crate::memory::TaskShape) -> crate::memory::Footprint;

    /// Checks the sizes that depend on the training data, such as a fragment longer than
    /// every trajectory (which padding would fill almost entirely, at the cost of a
    /// network over that length). Methods without such sizes keep this default, which
    /// accepts every configuration.
    fn check_task(&self, _task: &crate::memory::TaskShape) -> Result<(), Self::Error> {
        Ok(())
    }

    /// Brings a configuration recorded by an earlier version (a checkpoint's, already
    /// nested by [`nest_flat_keys`]) to today's reading, for the keys whose default
    /// changed in a way that decides what a saved run does. Nothing by default.
    fn upgrade_recorded(_recorded: &mut serde_json::Value) {}

    /// [`RunConfig::footprint`] checked against the memory available now, as this
    /// configuration's error.
    fn check_footprint(
        &self,
        job: &str,
        task: &crate::memory::TaskShape,
    ) -> Result<(), Self::Error> {
        self.footprint(task)
            .check(job)
            .map_err(|e| ConfigError::TooLarge(e.to_string()).into())
    }

    /// A named preset (see [`RunConfig::PRESETS`]).
    fn preset(name: &str) -> Result<Self, Self::Error> {
        Self::named_preset(name).ok_or_else(|| {
            ConfigError::UnknownPreset {
                name: name.to_string(),
                expected: Self::PRESETS.join(" or "),
            }
            .into()
        })
    }

    /// Reads a config file (`.toml` or `.json`); missing keys take the defaults of the
    /// first preset (a `[train]` table that sets only `steps` keeps the method's batch
    /// size). A file written with the flat keys of before the shared settings were nested
    /// (`train_steps`, `augmentation`, …; see [`NESTED_KEYS`]) reads the same.
    fn from_file(path: &std::path::Path) -> Result<Self, Self::Error> {
        // A file in today's layout reads as it is (infinite values and the lines of bad
        // ones included); the shared tables have no defaults of their own, so a file that
        // sets part of one, or is written flat, is read again over the method's defaults.
        let cfg = match read_config_file::<Self>(path) {
            Ok(cfg) => cfg,
            Err(direct) => {
                let file: serde_json::Value = read_config_file(path).map_err(ConfigError::File)?;
                let over_defaults = |mut file: serde_json::Value| {
                    nest_flat_keys(&mut file);
                    let defaults =
                        Self::named_preset(Self::PRESETS[0]).expect("the first preset exists");
                    let mut merged = serde_json::to_value(defaults).expect("config serialises");
                    merge_over(&mut merged, file);
                    serde_json::from_value::<Self>(merged)
                };
                let flat: Vec<(&str, &str)> = NESTED_KEYS
                    .iter()
                    .filter(|(key, _)| file.get(*key).is_some())
                    .copied()
                    .collect();
                over_defaults(file.clone()).map_err(|e| {
                    if flat.is_empty() {
                        return ConfigError::File(direct);
                    }
                    // An old flat file's own keys are unknown to today's layout, so the
                    // direct error would name one of them: name the key whose value is
                    // wrong (the one without which the file reads), if it is one of those.
                    let culprit = flat.iter().find(|(key, _)| {
                        let mut without = file.clone();
                        without.as_object_mut().expect("a table").remove(*key);
                        over_defaults(without).is_ok()
                    });
                    ConfigError::File(match culprit {
                        Some((key, nested)) => {
                            format!("{}: {key} (now {nested}): {e}", path.display())
                        }
                        None => format!("{}: {e}", path.display()),
                    })
                })?
            }
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Applies `key=value` overrides (see [`apply_overrides`]) and checks the result.
    fn with_overrides(&self, overrides: &[String]) -> Result<Self, Self::Error> {
        let cfg = apply_overrides(self, overrides).map_err(ConfigError::Override)?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// The largest learning rate accepted. Adam moves each weight by about the learning rate
/// per step, so above 1 every weight moves by more than its own scale each step (a learning
/// rate of 1e18 trained to non-finite weights).
pub const MAX_LEARNING_RATE: f64 = 1.0;

/// The largest weight decay accepted: AdamW scales each weight by 1 − lr·wd per step.
pub const MAX_WEIGHT_DECAY: f64 = 1.0;

/// The largest |return target| accepted, in units of the data's normalised returns (1 is
/// the data's best): far beyond it the condition leaves every value the network was
/// trained on, and -1e300 planned NaN actions.
pub const MAX_RETURN_TARGET: f64 = 100.0;

/// Checks that `key`'s `value` lies in `(0, max]` (`positive`) or `[0, max]`; the message
/// names the key, its value and the range.
pub fn check_range(key: &str, value: f64, positive: bool, max: f64) -> Result<(), ConfigError> {
    let low_ok = if positive { value > 0.0 } else { value >= 0.0 };
    if low_ok && value <= max {
        return Ok(());
    }
    let open = if positive { "(" } else { "[" };
    Err(ConfigError::BadValue {
        key: key.to_string(),
        message: format!("{key} = {value} must be in {open}0, {max}]"),
    })
}

/// Checks that `key`'s `value` lies in `[-max, max]`.
pub fn check_magnitude(key: &str, value: f64, max: f64) -> Result<(), ConfigError> {
    if value.abs() <= max {
        return Ok(());
    }
    Err(ConfigError::BadValue {
        key: key.to_string(),
        message: format!("{key} = {value} must be in [-{max}, {max}]"),
    })
}

/// Reads a config file (`.json` or `.toml`; any other extension is refused); keys it does
/// not set take the type's serde defaults. Errors name the file.
pub fn read_config_file<T: DeserializeOwned>(path: &std::path::Path) -> Result<T, String> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    // Known formats only: a YAML file read as TOML could parse into something else.
    let json = match ext.as_deref() {
        Some("json") => true,
        Some("toml") => false,
        other => {
            return Err(format!(
                "{}: {} config files are not read; expected a .toml or .json file",
                path.display(),
                other.map_or("extension-less".to_string(), |e| format!(".{e}"))
            ))
        }
    };
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if json {
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    } else {
        parse_toml(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// Parses TOML `text`, with an error of one line: `line L, column C: what was wrong`
/// (toml's own report spans several lines, with the source line and a caret).
pub fn parse_toml<T: DeserializeOwned>(text: &str) -> Result<T, String> {
    toml::from_str(text).map_err(|e| {
        let what = e
            .message()
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join("; ");
        match e.span() {
            Some(span) => {
                let start = span.start.min(text.len());
                let before = &text[..start];
                let line = before.matches('\n').count() + 1;
                let line_start = before.rfind('\n').map_or(0, |i| i + 1);
                let column = start - line_start + 1;
                // The key of a `key = value` line, so the message names what was wrong.
                let source = text[line_start..].lines().next().unwrap_or("");
                match source.split_once('=').map(|(k, _)| k.trim()) {
                    Some(key) if !key.is_empty() && !key.starts_with('#') => {
                        format!("TOML error at line {line}, column {column} (key {key}): {what}")
                    }
                    _ => format!("TOML error at line {line}, column {column}: {what}"),
                }
            }
            None => format!("TOML error: {what}"),
        }
    })
}

/// The keys every method's configuration shares, as configurations wrote them before they
/// were nested (`train` for the schedule, `data` for the training data's augmentation and
/// scaling), each with the dotted key it has now. Old `config.json` files, checkpoints and
/// config files are read through [`nest_flat_keys`]; `--set` takes the old keys as aliases
/// ([`apply_overrides`]).
pub const NESTED_KEYS: &[(&str, &str)] = &[
    ("train_steps", "train.steps"),
    ("batch_size", "train.batch_size"),
    ("log_every", "train.log_every"),
    ("checkpoint_every", "train.checkpoint_every"),
    ("seed", "train.seed"),
    ("augmentation", "data.augmentation"),
    ("state_scaling", "data.state_scaling"),
];

/// Moves the flat keys of [`NESTED_KEYS`] that a configuration `value` still has at its
/// top into their nested places (`train_steps` → `train.steps`); a value already nested is
/// left as it is. Returns whether anything moved.
pub fn nest_flat_keys(value: &mut serde_json::Value) -> bool {
    let Some(obj) = value.as_object_mut() else {
        return false;
    };
    let mut moved = false;
    for (flat, nested) in NESTED_KEYS {
        let Some(v) = obj.remove(*flat) else {
            continue;
        };
        let (section, key) = nested.split_once('.').expect("nested keys are dotted");
        let table = obj
            .entry(section.to_string())
            .or_insert_with(|| serde_json::Value::Object(Default::default()));
        if let Some(t) = table.as_object_mut() {
            // A key given in both layouts: the nested one is the newer.
            t.entry(key.to_string()).or_insert(v);
            moved = true;
        }
    }
    moved
}

/// `key` with an old flat first segment (see [`NESTED_KEYS`]) replaced by its nested
/// place, where the configuration `value` has no such top-level key but has the section:
/// `train_steps` → `train.steps`, `augmentation.stop_step` → `data.augmentation.stop_step`.
/// Any other key comes back as it is.
fn nested_alias(value: &serde_json::Value, key: &str) -> String {
    let (first, rest) = match key.split_once('.') {
        Some((f, r)) => (f, Some(r)),
        None => (key, None),
    };
    let Some(obj) = value.as_object() else {
        return key.to_string();
    };
    if obj.contains_key(first) {
        return key.to_string();
    }
    match NESTED_KEYS.iter().find(|(flat, _)| *flat == first) {
        Some((_, nested)) if obj.contains_key(nested.split_once('.').expect("dotted").0) => {
            match rest {
                Some(r) => format!("{nested}.{r}"),
                None => nested.to_string(),
            }
        }
        _ => key.to_string(),
    }
}

/// Writes `over`'s keys into `base`, table by table. A tagged table (one with a `kind`)
/// that names another variant than `base`'s replaces it whole, as `--set
/// augmentation.kind=…` does.
fn merge_over(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot @ serde_json::Value::Object(_)) if v.is_object() => {
                        let other_variant = v
                            .get("kind")
                            .is_some_and(|kind| slot.get("kind") != Some(kind));
                        if other_variant {
                            *slot = v;
                        } else {
                            merge_over(slot, v);
                        }
                    }
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// Applies `key=value` overrides to `cfg` (dotted keys reach nested fields, e.g.
/// `data.augmentation.lambda0=0.5`; the flat keys of [`NESTED_KEYS`] are aliases,
/// `train_steps=5` sets `train.steps`). Values are JSON when they parse as JSON (numbers,
/// booleans, lists), strings otherwise. Setting a `kind` to another variant replaces the
/// whole tagged object, e.g. `augmentation.kind=none`; setting it to the variant it has
/// keeps its fields. Unknown keys are refused with the known ones.
pub fn apply_overrides<T: Serialize + DeserializeOwned>(
    cfg: &T,
    overrides: &[String],
) -> Result<T, String> {
    let mut v = serde_json::to_value(cfg).expect("config serialises");
    // Overrides applied while the configuration still read: the next one is the first of
    // those that left it unreadable for good, the one an error names.
    let mut readable_until = 0;
    for (i, o) in overrides.iter().enumerate() {
        let (key, value) = o
            .split_once('=')
            .ok_or_else(|| format!("--set '{o}': expected key=value"))?;
        let parsed: serde_json::Value = serde_json::from_str(value)
            .unwrap_or_else(|_| serde_json::Value::String(value.to_string()));
        let key = nested_alias(&v, key);
        let parts: Vec<&str> = key.split('.').collect();
        set_path(&mut v, &parts, parsed).map_err(|m| format!("--set '{o}': {m}"))?;
        if let Ok(read) = serde_json::from_value::<T>(v.clone()) {
            readable_until = i + 1;
            if parts.last() == Some(&"kind") {
                // A new variant starts with its defaults, so later overrides can name its
                // fields (`augmentation.kind=mixup`, then `augmentation.extra=32`).
                // Variants with required fields stay bare until those are set.
                v = serde_json::to_value(read).expect("config serialises");
            }
        }
    }
    serde_json::from_value(v).map_err(|e| match overrides.get(readable_until) {
        Some(o) => format!("--set '{o}': {e}"),
        None => format!("--set: {e}"),
    })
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
    let variant_field = rest.is_empty() && (obj.contains_key("kind") || *first == "kind");
    if !obj.contains_key(*first) && rest == ["kind"] {
        // A tagged field left out of the serialised defaults (written only when it is
        // not its default, like a planner's `network`): choosing its variant creates it.
        // Deserialising the result refuses a key that is no field at all.
        obj.insert(
            first.to_string(),
            serde_json::Value::Object(Default::default()),
        );
    }
    if !obj.contains_key(*first) && !variant_field {
        return Err(format!(
            "unknown key '{first}' (known here: {})",
            obj.keys().cloned().collect::<Vec<_>>().join(", ")
        ));
    }
    if rest.is_empty() {
        if *first == "kind" {
            if obj.get("kind") == Some(&value) {
                // The variant already chosen: its fields stay as they are, so that a
                // configuration's own value (`sampler.kind=ddim`) is a no-op.
                return Ok(());
            }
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

/// Every leaf of a JSON configuration with its dotted key (`augmentation.lambda0`), in key
/// order; arrays and `null` are leaves, an empty table has none.
pub fn json_leaves(value: &serde_json::Value) -> Vec<(String, &serde_json::Value)> {
    fn walk<'a>(
        prefix: &str,
        v: &'a serde_json::Value,
        out: &mut Vec<(String, &'a serde_json::Value)>,
    ) {
        match v {
            serde_json::Value::Object(map) => {
                for (k, child) in map {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&key, child, out);
                }
            }
            leaf => out.push((prefix.to_string(), leaf)),
        }
    }
    let mut out = Vec::new();
    walk("", value, &mut out);
    out
}

/// The keys in which two JSON values (configurations, dataset specifications) differ, each
/// with its value in `then` and in `now` (`None`: unset there); nested keys are joined with
/// dots, tables compared key by key, anything else whole.
pub fn json_key_differences<'a>(
    then: &'a serde_json::Value,
    now: &'a serde_json::Value,
) -> Vec<(
    String,
    Option<&'a serde_json::Value>,
    Option<&'a serde_json::Value>,
)> {
    type Difference<'a> = (
        String,
        Option<&'a serde_json::Value>,
        Option<&'a serde_json::Value>,
    );
    fn walk<'a>(
        path: &str,
        a: Option<&'a serde_json::Value>,
        b: Option<&'a serde_json::Value>,
        out: &mut Vec<Difference<'a>>,
    ) {
        use serde_json::Value::Object;
        match (a, b) {
            (Some(Object(x)), Some(Object(y))) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(&p, x.get(k), y.get(k), out);
                }
            }
            (a, b) if a != b => out.push((path.to_string(), a, b)),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", Some(then), Some(now), &mut out);
    out
}

/// A value of [`json_key_differences`] as a message: the value, or `(unset)`.
pub fn show_json(v: Option<&serde_json::Value>) -> String {
    v.map_or("(unset)".to_string(), |v| v.to_string())
}

/// The keys in which two JSON values differ ([`json_key_differences`]), as `key: A then, B
/// now`; empty when they are the same.
pub fn json_differences(then: &serde_json::Value, now: &serde_json::Value) -> Vec<String> {
    json_key_differences(then, now)
        .into_iter()
        .map(|(key, a, b)| format!("{key}: {} then, {} now", show_json(a), show_json(b)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Toy {
        steps: usize,
        lr: f64,
    }

    impl Default for Toy {
        fn default() -> Self {
            Self { steps: 10, lr: 0.1 }
        }
    }

    impl RunConfig for Toy {
        type Error = ConfigError;
        const PRESETS: &'static [&'static str] = &["small", "big"];

        fn named_preset(name: &str) -> Option<Self> {
            match name {
                "small" => Some(Self::default()),
                "big" => Some(Self {
                    steps: 1000,
                    ..Self::default()
                }),
                _ => None,
            }
        }

        fn validate(&self) -> Result<(), ConfigError> {
            if self.lr > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::BadValue {
                    key: "lr".into(),
                    message: format!("lr = {} must be > 0", self.lr),
                })
            }
        }

        fn footprint(&self, _task: &crate::memory::TaskShape) -> crate::memory::Footprint {
            let mut f = crate::memory::Footprint::new();
            f.add(format!("steps = {}", self.steps), self.steps as u128);
            f
        }
    }

    /// toml's report of a bad file (4–5 lines with the source and a caret) becomes one
    /// line naming the line and column.
    #[test]
    fn toml_errors_are_one_line_with_their_position() {
        let e = parse_toml::<Toy>("lr = 0.5\nsteps = \"x\"\n").unwrap_err();
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(
            e.starts_with("TOML error at line 2, column 9 (key steps): "),
            "{e}"
        );
        assert!(e.contains("expected usize"), "{e}");
        // An override of the wrong type is named, not only the type.
        let e = Toy::default()
            .with_overrides(&["lr=0.5".into(), "steps=x".into()])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--set 'steps=x': invalid type"), "{e}");
        let e = parse_toml::<Toy>("steps = \n").unwrap_err();
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(
            e.starts_with("TOML error at line 1, column 9 (key steps): "),
            "{e}"
        );
    }

    #[test]
    fn presets_files_and_overrides_share_one_path_with_its_checks() {
        assert_eq!(Toy::preset("big").unwrap().steps, 1000);
        let err = Toy::preset("huge").unwrap_err();
        assert!(matches!(err, ConfigError::UnknownPreset { .. }), "{err:?}");
        assert_eq!(
            err.to_string(),
            "unknown preset 'huge' (expected small or big)"
        );

        let cfg = Toy::default().with_overrides(&["steps=7".into()]).unwrap();
        assert_eq!(cfg, Toy { steps: 7, lr: 0.1 });
        // The override is applied and then checked, typos included.
        let err = Toy::default().with_overrides(&["lr=0".into()]).unwrap_err();
        // A bad value is matched by its key, not by parsing the message.
        assert_eq!(err.key(), Some("lr"), "{err:?}");
        assert!(err.to_string().contains("lr = 0 must be > 0"), "{err}");
        assert!(matches!(
            Toy::default().with_overrides(&["stpes=7".into()]),
            Err(ConfigError::Override(_))
        ));

        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let good = dir.join("good.toml");
        std::fs::write(&good, "steps = 3\n").unwrap();
        assert_eq!(Toy::from_file(&good).unwrap(), Toy { steps: 3, lr: 0.1 });
        let bad = dir.join("bad.json");
        std::fs::write(&bad, r#"{"lr": -1.0}"#).unwrap();
        let err = Toy::from_file(&bad).unwrap_err();
        assert_eq!(err.key(), Some("lr"));
        assert!(err.to_string().contains("lr = -1 must be > 0"), "{err}");
        let typo = dir.join("typo.toml");
        std::fs::write(&typo, "step = 3\n").unwrap();
        let err = Toy::from_file(&typo).unwrap_err();
        assert!(matches!(err, ConfigError::File(_)), "{err:?}");
        assert!(
            err.to_string().contains("typo.toml"),
            "names the file: {err}"
        );
    }

    /// A configuration in the nested layout of the methods' (`train`, `data`).
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Nested {
        lr: f64,
        train: Schedule,
        data: Data,
    }

    /// Without defaults of its own, as `diffmorl_train::TrainSettings`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Schedule {
        steps: usize,
        batch_size: usize,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Data {
        augmentation: Aug,
    }

    impl Default for Data {
        fn default() -> Self {
            Self {
                augmentation: Aug::Plain,
            }
        }
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
    enum Aug {
        Plain,
        Mixup { lambda0: f64 },
    }

    impl Default for Nested {
        /// A method's own schedule, not the schedule type's defaults.
        fn default() -> Self {
            Self {
                lr: 0.1,
                train: Schedule {
                    steps: 50,
                    batch_size: 64,
                },
                data: Data {
                    augmentation: Aug::Mixup { lambda0: 0.2 },
                },
            }
        }
    }

    impl RunConfig for Nested {
        type Error = ConfigError;

        fn named_preset(name: &str) -> Option<Self> {
            (name == "cpu").then(Self::default)
        }

        fn validate(&self) -> Result<(), ConfigError> {
            Ok(())
        }

        fn footprint(&self, _task: &crate::memory::TaskShape) -> crate::memory::Footprint {
            crate::memory::Footprint::new()
        }
    }

    /// Configurations written flat before `train` and `data` existed read into the nested
    /// layout, from a file and as `--set` keys; a file that sets part of `train` keeps the
    /// method's other values.
    #[test]
    fn the_flat_keys_of_before_read_into_the_nested_layout() {
        let base = Nested::default();
        let set =
            |o: &[&str]| base.with_overrides(&o.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        // The old keys are aliases of the nested ones.
        let c = set(&["train_steps=7", "batch_size=3"]).unwrap();
        assert_eq!(
            c.train,
            Schedule {
                steps: 7,
                batch_size: 3
            }
        );
        assert_eq!(set(&["train.steps=8"]).unwrap().train.steps, 8);
        let c = set(&["augmentation.kind=plain"]).unwrap();
        assert_eq!(c.data.augmentation, Aug::Plain);
        assert_eq!(
            set(&["augmentation.lambda0=4"]).unwrap().data.augmentation,
            Aug::Mixup { lambda0: 4.0 }
        );
        let e = set(&["trian_steps=7"]).unwrap_err().to_string();
        assert!(e.contains("unknown key 'trian_steps'"), "{e}");
        // A configuration that still has the flat key keeps it as its own.
        assert_eq!(
            Toy::default()
                .with_overrides(&["steps=4".into()])
                .unwrap()
                .steps,
            4
        );

        // A value in the old layout, as config.json and checkpoints hold it.
        let mut old = serde_json::json!({
            "lr": 0.5, "train_steps": 9, "batch_size": 2,
            "augmentation": {"kind": "plain"}
        });
        assert!(nest_flat_keys(&mut old));
        let read: Nested = serde_json::from_value(old.clone()).unwrap();
        assert_eq!(
            read.train,
            Schedule {
                steps: 9,
                batch_size: 2
            }
        );
        assert_eq!(read.data.augmentation, Aug::Plain);
        assert!(!nest_flat_keys(&mut old), "a nested value stays as it is");
        assert_eq!(serde_json::from_value::<Nested>(old).unwrap(), read);

        let tmp = tempfile::tempdir().unwrap();
        let file = |name: &str, text: &str| {
            let p = tmp.path().join(name);
            std::fs::write(&p, text).unwrap();
            Nested::from_file(&p)
        };
        let flat = file(
            "flat.toml",
            "train_steps = 9\n[augmentation]\nkind = \"plain\"\n",
        )
        .unwrap();
        assert_eq!(
            flat.train,
            Schedule {
                steps: 9,
                batch_size: 64
            }
        );
        assert_eq!(flat.data.augmentation, Aug::Plain);
        // Part of a table: the rest is the method's.
        let part = file("part.toml", "[train]\nsteps = 4\n").unwrap();
        assert_eq!(
            part.train,
            Schedule {
                steps: 4,
                batch_size: 64
            }
        );
        let json = file("old.json", r#"{"train_steps": 3, "lr": 0.2}"#).unwrap();
        let e = file("old-typo.json", r#"{"train_steps": 3, "lrr": 0.2}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("old-typo.json") && e.contains("lrr"), "{e}");
        // Today's layout keeps values JSON cannot hold.
        let inf = file("inf.toml", "lr = inf\n[train]\nsteps = 2\nbatch_size = 3\n").unwrap();
        assert!(inf.lr.is_infinite());
        assert_eq!(
            (json.train.steps, json.train.batch_size, json.lr),
            (3, 64, 0.2)
        );
        // A bad value still names its line.
        let e = file("bad.toml", "[train]\nsteps = \"x\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.toml") && e.contains("line 2"), "{e}");
        let e = file("typo.toml", "[train]\nstep = 4\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("typo.toml") && e.contains("step"), "{e}");
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(tag = "kind", rename_all = "snake_case")]
    enum Sampler {
        Ddim { steps: usize },
        Ddpm,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct WithSampler {
        sampler: Sampler,
    }

    #[test]
    fn setting_a_kind_to_its_own_variant_keeps_its_fields_and_another_replaces_them() {
        let cfg = WithSampler {
            sampler: Sampler::Ddim { steps: 8 },
        };
        let set = |o: &[&str]| {
            apply_overrides(&cfg, &o.iter().map(|s| s.to_string()).collect::<Vec<_>>())
        };
        // What `diffmorl methods --keys` prints for a key is a value `--set` takes.
        assert_eq!(set(&["sampler.kind=ddim"]).unwrap(), cfg);
        assert_eq!(
            set(&["sampler.steps=4", "sampler.kind=ddim"])
                .unwrap()
                .sampler,
            Sampler::Ddim { steps: 4 }
        );
        assert_eq!(set(&["sampler.kind=ddpm"]).unwrap().sampler, Sampler::Ddpm);
        // A variant chosen anew starts bare: its required fields must be set.
        let e = set(&["sampler.kind=ddpm", "sampler.kind=ddim"]).unwrap_err();
        assert!(e.contains("missing field `steps`"), "{e}");
        assert_eq!(
            set(&["sampler.kind=ddpm", "sampler.kind=ddim", "sampler.steps=3"])
                .unwrap()
                .sampler,
            Sampler::Ddim { steps: 3 }
        );
    }
}
