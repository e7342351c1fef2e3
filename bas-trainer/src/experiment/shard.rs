//! Slices of a sweep (`--shard K/N`) and `bas-trainer merge`.
//!
//! Shard `K` of `N` runs the repetitions `r` with `r % N == K - 1` (every job of a
//! repetition lands in the same shard) and writes `partial-K-of-N.json`: the protocol,
//! the shard and its records. `merge` reads the partials of an experiment, checks that
//! they share one protocol and cover shards `1..=N` exactly once, puts the records back
//! in job order and finishes exactly as a single run does. The bicycle's sweeps of
//! different controllers (`controllers`, run apart for their cost) merge into one.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{Protocol, Record};
use crate::error::{Result, TrainError};

/// Slice `k` (1-based) of `n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which slice, from 1.
    pub k: usize,
    /// How many slices.
    pub n: usize,
}

impl Shard {
    /// Whether repetition `rep` belongs to this slice.
    pub fn contains(&self, rep: usize) -> bool {
        rep % self.n == self.k - 1
    }

    /// `partial-K-of-N.json`.
    pub fn file_name(&self) -> String {
        format!("partial-{}-of-{}.json", self.k, self.n)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("--shard {s}: expected K/N with 1 <= K <= N, e.g. 2/8");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || n == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

/// What a shard writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    /// Format marker.
    pub format: String,
    /// The sweep's settings.
    pub protocol: Protocol,
    /// Which slice.
    pub shard: Shard,
    /// Its records, in job order.
    pub records: Vec<Record>,
}

const FORMAT: &str = "bas-trainer-partial-1";

/// Writes a shard's partial result into `dir`.
pub fn write_partial(
    dir: &Path,
    protocol: &Protocol,
    shard: Shard,
    records: &[Record],
) -> Result<()> {
    let p = Partial {
        format: FORMAT.into(),
        protocol: protocol.clone(),
        shard,
        records: records.to_vec(),
    };
    let text = serde_json::to_string(&p)
        .map_err(|e| TrainError::Config(format!("serialising the partial result: {e}")))?;
    crate::atomic::write(&dir.join(shard.file_name()), text.as_bytes())
}

fn find_partials(path: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if path.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| TrainError::io(path, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                find_partials(&p, out)?;
            } else if p
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("partial-") && n.ends_with(".json"))
            {
                out.push(p);
            }
        }
        Ok(())
    } else if path.is_file() {
        out.push(path.to_path_buf());
        Ok(())
    } else {
        Err(TrainError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
        ))
    }
}

/// Reads partials and combines those of each experiment into its records, in job order.
pub fn merge_partials(paths: &[PathBuf]) -> Result<Vec<(Protocol, Vec<Record>)>> {
    let mut files = Vec::new();
    for p in paths {
        find_partials(p, &mut files)?;
    }
    if files.is_empty() {
        return Err(TrainError::Config(
            "merge: no partial-K-of-N.json files found".into(),
        ));
    }
    files.sort();
    files.dedup();
    let mut by: BTreeMap<&'static str, Vec<(PathBuf, Partial)>> = BTreeMap::new();
    for f in files {
        let text = std::fs::read_to_string(&f).map_err(|e| TrainError::io(&f, e))?;
        let p: Partial = serde_json::from_str(&text).map_err(|e| {
            TrainError::Config(format!("{}: not a partial result: {e}", f.display()))
        })?;
        if p.format != FORMAT {
            return Err(TrainError::Config(format!(
                "{}: unknown format '{}'",
                f.display(),
                p.format
            )));
        }
        by.entry(p.protocol.name()).or_default().push((f, p));
    }
    let mut out = Vec::new();
    for (name, parts) in by {
        // One sweep per protocol, in the order their first partial sorts.
        let mut sweeps: Vec<(Protocol, Vec<(PathBuf, Partial)>)> = Vec::new();
        for (f, p) in parts {
            match sweeps.iter_mut().find(|(q, _)| *q == p.protocol) {
                Some((_, v)) => v.push((f, p)),
                None => sweeps.push((p.protocol.clone(), vec![(f, p)])),
            }
        }
        // Sweeps of different controllers join before any is checked, so that a slice
        // run with other settings is named as such, not as a missing shard.
        let mut joined = sweeps[0].0.clone();
        for (p, parts) in &sweeps[1..] {
            joined = joined.joined(p).ok_or_else(|| {
                TrainError::Config(format!(
                    "merge {name}: {} and {} come from different settings (only the \
                     bicycle's sweeps join, where their controllers alone differ, none in both)",
                    sweeps[0].1[0].0.display(),
                    parts[0].0.display()
                ))
            })?;
        }
        let several = sweeps.len() > 1;
        let mut records = Vec::new();
        for (_, parts) in sweeps {
            records.extend(merge_sweep(name, parts)?);
        }
        if several {
            for r in &mut records {
                // Every record is of a job of its own sweep, so it has one in the join.
                r.job = joined.job_of(r).ok_or_else(|| {
                    TrainError::Config(format!("merge {name}: a record outside its sweep"))
                })?;
            }
            records.sort_by_key(|r| r.job);
        }
        out.push((joined, records));
    }
    Ok(out)
}

/// The records of one sweep's partials (one protocol), checked to cover its shards
/// `1..=N` once each and every job, in job order.
fn merge_sweep(name: &str, parts: Vec<(PathBuf, Partial)>) -> Result<Vec<Record>> {
    let (f0, first) = &parts[0];
    let n = first.shard.n;
    let mut seen = vec![None::<&Path>; n];
    for (f, p) in &parts {
        if p.shard.n != n {
            return Err(TrainError::Config(format!(
                "merge {name}: {} is a slice of {} but {} of {n}",
                f.display(),
                p.shard.n,
                f0.display()
            )));
        }
        if let Some(prev) = seen[p.shard.k - 1] {
            return Err(TrainError::Config(format!(
                "merge {name}: shard {} appears twice ({} and {})",
                p.shard,
                prev.display(),
                f.display()
            )));
        }
        seen[p.shard.k - 1] = Some(f);
    }
    if let Some(k) = seen.iter().position(Option::is_none) {
        return Err(TrainError::Config(format!(
            "merge {name}: shard {}/{n} is missing from the sweep of {}",
            k + 1,
            f0.display()
        )));
    }
    let want: Vec<usize> = first.protocol.jobs().iter().map(|j| j.index).collect();
    let mut records: Vec<Record> = parts.into_iter().flat_map(|(_, p)| p.records).collect();
    records.sort_by_key(|r| r.job); // stable: keeps each job's own order
    let mut have: Vec<usize> = records.iter().map(|r| r.job).collect();
    have.dedup();
    if have != want {
        return Err(TrainError::Config(format!(
            "merge {name}: the partials do not hold every job of the sweep"
        )));
    }
    Ok(records)
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn shard_parses_and_slices() {
        let s: Shard = "2/3".parse().unwrap();
        assert_eq!(s, Shard { k: 2, n: 3 });
        assert!(s.contains(1) && s.contains(4) && !s.contains(0));
        for bad in ["0/3", "4/3", "1", "a/b", "1/0"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
