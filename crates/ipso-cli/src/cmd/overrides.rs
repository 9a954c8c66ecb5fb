//! `--set KEY=VALUE` overrides: dotted keys into a TOML document (`train.lr=3e-4`,
//! `ipso.alignment.noise_level=0.05`), the value read as TOML (a number, a boolean, a quoted
//! string, an array) or else as a bare string. The document is then checked by the same
//! deserialisation as a file, so a misspelt key or a wrong type is refused by name.

use anyhow::{Result, bail};

/// One parsed `--set`: the dotted key's parts and the value.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The key's parts (`["train", "lr"]`).
    pub path: Vec<String>,
    /// The value.
    pub value: toml::Value,
}

/// Parse `KEY=VALUE` (the text the user typed, for messages).
pub fn parse(text: &str) -> Result<Override> {
    let Some((key, value)) = text.split_once('=') else {
        bail!("--set {text}: expected KEY=VALUE (e.g. train.lr=3e-4)");
    };
    let path: Vec<String> = key
        .trim()
        .split('.')
        .map(|p| p.trim().to_string())
        .collect();
    if path.iter().any(|p| p.is_empty()) {
        bail!("--set {text}: the key `{key}` has an empty part");
    }
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    Ok(Override {
        path,
        value: parsed,
    })
}

/// Lay `over` onto `doc`, making tables on the way; refuses to go through a value that is not
/// a table (`train.lr.x=1`).
pub fn apply(doc: &mut toml::Value, over: &Override) -> Result<()> {
    let mut at = doc;
    let (last, parents) = over.path.split_last().expect("a parsed key has a part");
    for (i, part) in parents.iter().enumerate() {
        let toml::Value::Table(t) = at else {
            bail!(
                "--set {}: `{}` is not a table",
                over.path.join("."),
                over.path[..i].join(".")
            );
        };
        at = t
            .entry(part.clone())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    }
    let toml::Value::Table(t) = at else {
        bail!(
            "--set {}: `{}` is not a table",
            over.path.join("."),
            parents.join(".")
        );
    };
    t.insert(last.clone(), over.value.clone());
    Ok(())
}

/// Lay the keys of `over` onto `base`, table by table (a methods file over the defaults).
pub fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dotted_keys_set_nested_values_of_their_type() {
        let mut doc: toml::Value = toml::from_str("[train]\nlr = 1e-4\nsteps = 10\n").unwrap();
        for s in [
            "train.lr=3e-4",
            "train.steps = 20",
            "data.mirror=true",
            "model.down_dims=[8, 16]",
            "name=run2",
        ] {
            apply(&mut doc, &parse(s).unwrap()).unwrap();
        }
        assert_eq!(doc["train"]["lr"].as_float(), Some(3e-4));
        assert_eq!(doc["train"]["steps"].as_integer(), Some(20));
        assert_eq!(doc["data"]["mirror"].as_bool(), Some(true));
        assert_eq!(doc["model"]["down_dims"].as_array().unwrap().len(), 2);
        assert_eq!(doc["name"].as_str(), Some("run2"));
    }

    #[test]
    fn malformed_overrides_are_refused_with_what_was_typed() {
        for (s, needle) in [
            ("train.lr", "expected KEY=VALUE"),
            ("train..lr=1", "empty part"),
            ("=1", "empty part"),
        ] {
            let e = parse(s).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains(s), "{e}");
        }
        let mut doc: toml::Value = toml::from_str("[train]\nlr = 1e-4\n").unwrap();
        let e = apply(&mut doc, &parse("train.lr.x=1").unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("`train.lr` is not a table"), "{e}");
    }
}
