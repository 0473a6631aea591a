//! Config overrides: `--set key=value` and a sweep file's runs (`--set-from-index`).
//!
//! An override names a config field by its dotted path (`loss.gamma.end`) and gives a TOML
//! value of the field's type. Overrides apply to the config file's table before it is read, so
//! an unknown key or a value of the wrong type is refused by the same checks as in the file.

use serde::Deserialize;
use std::path::Path;

/// Largest sweep file read (a sweep of a thousand runs is well under this).
pub const MAX_SWEEP_BYTES: u64 = 1 << 20;

/// Most runs a sweep file may list.
pub const MAX_SWEEP_RUNS: usize = 100_000;

/// One `key = value` override.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// Dotted path of the field.
    pub key: String,
    /// Its new value.
    pub value: toml::Value,
}

fn check_key(key: &str) -> Result<(), String> {
    if key.is_empty()
        || key.split('.').any(|part| {
            part.is_empty()
                || !part
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        })
    {
        return Err(format!(
            "`{}` is not a config key (dotted names such as loss.gamma.end)",
            key.escape_debug()
        ));
    }
    Ok(())
}

impl Override {
    /// Parses `key=value`; the value is TOML (`0.35`, `5`, `true`, `"text"`, `[1, 2]`), and a
    /// bare word is read as a string.
    pub fn parse(s: &str) -> Result<Override, String> {
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| format!("--set takes key=value, not `{}`", s.escape_debug()))?;
        let key = key.trim();
        check_key(key)?;
        let text = value.trim();
        let value = match toml::from_str::<toml::Table>(&format!("v = {text}")) {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(String::new())),
            Err(_)
                if !text.is_empty()
                    && text
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || "_-.*+/".contains(c)) =>
            {
                toml::Value::String(text.to_owned())
            }
            Err(_) => {
                return Err(format!(
                    "--set {key}: `{}` is not a TOML value",
                    text.escape_debug()
                ));
            }
        };
        Ok(Override {
            key: key.to_owned(),
            value,
        })
    }
}

/// Applies `overrides` in order to the config table `t`; tables on the path are created as
/// needed. Fails where the path crosses a value that is not a table.
pub fn apply(t: &mut toml::Table, overrides: &[Override]) -> Result<(), String> {
    for o in overrides {
        check_key(&o.key)?;
        let mut parts: Vec<&str> = o.key.split('.').collect();
        let last = parts.pop().unwrap_or_default();
        let mut at = &mut *t;
        for (i, p) in parts.iter().enumerate() {
            let entry = at
                .entry((*p).to_owned())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            at = entry.as_table_mut().ok_or_else(|| {
                format!(
                    "--set {}: `{}` is a value, not a table",
                    o.key,
                    parts[..=i].join(".")
                )
            })?;
        }
        at.insert(last.to_owned(), o.value.clone());
    }
    Ok(())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    run: Vec<SweepRun>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepRun {
    name: String,
    #[serde(default)]
    set: toml::Table,
}

/// One run of a sweep file: its output name and its overrides (the file's `[set]` first).
#[derive(Clone, Debug, PartialEq)]
pub struct SweepEntry {
    /// The run's name (replaces the config's stem in every output file).
    pub name: String,
    /// Overrides, in the order they apply.
    pub overrides: Vec<Override>,
    /// Runs the sweep lists.
    pub runs: usize,
}

fn table_overrides(t: &toml::Table, what: &str) -> Result<Vec<Override>, String> {
    t.iter()
        .map(|(k, v)| {
            check_key(k).map_err(|e| format!("{what}: {e}"))?;
            Ok(Override {
                key: k.clone(),
                value: v.clone(),
            })
        })
        .collect()
}

/// Reads run `index` of the sweep file at `path`.
pub fn sweep_entry(path: &Path, index: u64) -> Result<SweepEntry, String> {
    let shown = path.display();
    let len = std::fs::metadata(path)
        .map_err(|e| format!("{shown}: {e}"))?
        .len();
    if len > MAX_SWEEP_BYTES {
        return Err(format!(
            "{shown}: {len} bytes, more than a sweep file may have ({MAX_SWEEP_BYTES})"
        ));
    }
    let src = std::fs::read_to_string(path).map_err(|e| format!("{shown}: {e}"))?;
    let sweep: SweepFile = toml::from_str(&src).map_err(|e| {
        format!(
            "{shown}: {}",
            e.message().lines().next().unwrap_or("not a sweep file")
        )
    })?;
    if sweep.run.is_empty() || sweep.run.len() > MAX_SWEEP_RUNS {
        return Err(format!(
            "{shown}: a sweep lists 1 to {MAX_SWEEP_RUNS} [[run]] entries, this one {}",
            sweep.run.len()
        ));
    }
    for (i, r) in sweep.run.iter().enumerate() {
        if r.name.is_empty()
            || !r
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
            || r.name.starts_with('.')
        {
            return Err(format!(
                "{shown}: run {i}: name `{}` (letters, digits, `.`, `_`, `-`)",
                r.name.escape_debug()
            ));
        }
        if sweep.run[..i].iter().any(|o| o.name == r.name) {
            return Err(format!("{shown}: run {i}: name `{}` is used twice", r.name));
        }
    }
    let runs = sweep.run.len();
    let run = usize::try_from(index)
        .ok()
        .and_then(|i| sweep.run.get(i))
        .ok_or_else(|| {
            format!(
                "{shown}: index {index} is outside its {runs} runs (0 to {})",
                runs - 1
            )
        })?;
    let mut overrides = table_overrides(&sweep.set, &format!("{shown}: [set]"))?;
    overrides.extend(table_overrides(
        &run.set,
        &format!("{shown}: run `{}`", run.name),
    )?);
    Ok(SweepEntry {
        name: run.name.clone(),
        overrides,
        runs,
    })
}

/// The array index of this task: `SLURM_ARRAY_TASK_ID`, else `JOB_COMPLETION_INDEX`.
pub fn array_index(var: impl Fn(&str) -> Option<String>) -> Result<u64, String> {
    let (name, v) = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
        .iter()
        .find_map(|k| var(k).map(|v| (*k, v)))
        .ok_or("--set-from-index: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set")?;
    v.trim().parse().map_err(|_| {
        format!(
            "--set-from-index: {name} `{}` is not a whole number",
            v.escape_debug()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_parse_as_toml_values() {
        let o = Override::parse("loss.gamma.end=0.35").unwrap();
        assert_eq!(o.key, "loss.gamma.end");
        assert_eq!(o.value, toml::Value::Float(0.35));
        assert_eq!(
            Override::parse("schedule.rounds=5").unwrap().value,
            toml::Value::Integer(5)
        );
        assert_eq!(
            Override::parse("eval.strategy=tf").unwrap().value,
            toml::Value::String("tf".into())
        );
        assert_eq!(
            Override::parse("note=\"a b\"").unwrap().value,
            toml::Value::String("a b".into())
        );
        for bad in ["novalue", "=3", "a..b=1", "a.b=[1,", "a b=1", "x=\u{1b}[2J"] {
            assert!(Override::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn overrides_apply_in_order_and_create_tables() {
        let mut t: toml::Table = toml::from_str("seed = 1\n[loss]\ngamma = 2.0\n").unwrap();
        let o = |s| Override::parse(s).unwrap();
        apply(&mut t, &[o("seed=2"), o("schedule.rounds=3"), o("seed=4")]).unwrap();
        assert_eq!(t["seed"].as_integer(), Some(4));
        assert_eq!(t["schedule"]["rounds"].as_integer(), Some(3));
        assert!(apply(&mut t, &[o("loss.gamma.end=1")]).is_err());
    }

    #[test]
    fn a_sweep_entry_is_its_set_then_its_runs_set() {
        let dir = std::env::temp_dir().join(format!("tfstl-sweep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("s.toml");
        std::fs::write(
            &p,
            "[set]\n\"eval.episodes\" = 0\n[[run]]\nname = \"a\"\n[run.set]\n\"seed\" = 3\n[[run]]\nname = \"b\"\n",
        )
        .unwrap();
        let e = sweep_entry(&p, 0).unwrap();
        assert_eq!((e.name.as_str(), e.runs), ("a", 2));
        let keys: Vec<&str> = e.overrides.iter().map(|o| o.key.as_str()).collect();
        assert_eq!(keys, ["eval.episodes", "seed"]);
        assert_eq!(sweep_entry(&p, 1).unwrap().overrides.len(), 1);
        assert!(
            sweep_entry(&p, 2)
                .unwrap_err()
                .contains("outside its 2 runs")
        );
        std::fs::write(&p, "[[run]]\nname = \"a\"\n[[run]]\nname = \"a\"\n").unwrap();
        assert!(sweep_entry(&p, 0).unwrap_err().contains("used twice"));
        std::fs::write(&p, "[[run]]\nname = \"../x\"\n").unwrap();
        assert!(sweep_entry(&p, 0).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_shipped_sweep_reads() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scale/ablation-sweep.toml");
        for i in 0..10 {
            let e = sweep_entry(&p, i).unwrap();
            assert_eq!(e.runs, 10);
            assert!(e.name.starts_with("gamma"), "{}", e.name);
        }
        assert_eq!(sweep_entry(&p, 3).unwrap().name, "gamma1.40-k5");
    }
}
