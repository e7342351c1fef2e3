//! Transitions logged by another tool: a CSV read by column names, in Gymnasium's
//! conventions, and what a batch learner needs to know about it before training.
//!
//! Columns: `episode`, the state columns, the action columns, `reward`, the `next_`
//! state columns, `terminated` and `truncated`, in any order; other columns are ignored.
//! `terminated` marks an absorbing next state (nothing to bootstrap from); `truncated`
//! an episode cut by a time limit, whose last next state is not absorbing. The layout
//! `collect` wrote before problem specs (`s0.., a0.., terminal`) is read too.

use std::collections::HashMap;
use std::path::Path;

use crate::error::{Result, TrainError};
use crate::samples::{Columns, Samples, Transition};
use crate::Problem;

/// A CSV's transitions and what reading them found.
#[derive(Clone, Debug, PartialEq)]
pub struct Logged {
    /// The transitions, in file order.
    pub samples: Samples,
    /// Distinct episode numbers.
    pub episodes: usize,
    /// Rows with `terminated` set.
    pub terminated: usize,
    /// Rows with `truncated` set.
    pub truncated: usize,
    /// Rows whose `next_` state is not the state of the next row of the same episode.
    pub discontinuities: usize,
    /// The line of the first such row.
    pub first_discontinuity: Option<u64>,
    /// Columns that were not used.
    pub ignored: Vec<String>,
    /// Whether the state and action columns were matched by position (`s0.., a0..`)
    /// rather than by the spec's names.
    pub numbered: bool,
}

impl Logged {
    /// One line per thing a person should know before training on these data.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if let Some(line) = self.first_discontinuity {
            w.push(format!(
                "{} of {} transitions have a next_ state that is not the next row's state in the same episode (first at line {line}): are the rows of each episode in order?",
                self.discontinuities,
                self.samples.rows.len()
            ));
        }
        w
    }
}

/// The trimmed header of `path`.
pub fn header_of(path: &Path) -> Result<Vec<String>> {
    let file = std::fs::File::open(path).map_err(|e| TrainError::io(path, e))?;
    header_from(file, path)
}

/// The trimmed header of the CSV text `input`; `path` names it in errors.
fn header_from(input: impl std::io::Read, path: &Path) -> Result<Vec<String>> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(input);
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| bad(path, 1, "1", e.to_string()))?
        .iter()
        .map(|s| s.trim().to_string())
        .collect();
    if header.iter().all(String::is_empty) {
        return Err(bad(
            path,
            1,
            "1",
            "the file is empty: expected a header line".into(),
        ));
    }
    Ok(header)
}

fn bad(path: &Path, line: u64, column: &str, message: String) -> TrainError {
    TrainError::Csv {
        path: path.to_path_buf(),
        line,
        column: column.to_string(),
        message,
    }
}

/// Reads the transitions CSV at `path` with the state and action columns `names`. With
/// a `problem`, the actions must lie in its ranges. Errors name the line and the column;
/// nothing is returned on error.
pub fn read(path: &Path, names: &Columns, problem: Option<&Problem>) -> Result<Logged> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    read_bytes(&bytes, path, names, problem)
}

/// [`read`] of CSV text already in memory (a table built by a binding, say); `path`
/// names it in errors.
pub fn read_bytes(
    bytes: &[u8],
    path: &Path,
    names: &Columns,
    problem: Option<&Problem>,
) -> Result<Logged> {
    let header = header_from(bytes, path)?;
    let mut index: HashMap<&str, usize> = HashMap::new();
    for (i, h) in header.iter().enumerate() {
        if index.insert(h.as_str(), i).is_some() {
            return Err(bad(
                path,
                1,
                &format!("{} ({h})", i + 1),
                format!("column '{h}' appears twice"),
            ));
        }
    }
    // The spec's names, or the numbered layout of the same shape.
    let numbered = Columns::numbered(names.states.len(), names.actions.len());
    let has_all = |c: &Columns| {
        c.states
            .iter()
            .chain(&c.actions)
            .all(|n| index.contains_key(n.as_str()))
    };
    let (cols, is_numbered) = if has_all(names) || !has_all(&numbered) {
        (names, *names == numbered)
    } else {
        (&numbered, true)
    };
    let expected = || {
        let mut h = vec!["episode".to_string()];
        h.extend(cols.states.iter().cloned());
        h.extend(cols.actions.iter().cloned());
        h.push("reward".into());
        h.extend(cols.states.iter().map(|n| format!("next_{n}")));
        h.extend(["terminated".into(), "truncated".into()]);
        h.join(",")
    };
    let need = |name: &str| -> Result<usize> {
        index.get(name).copied().ok_or_else(|| {
            bad(
                path,
                1,
                name,
                format!("no column '{name}' (expected {} in any order)", expected()),
            )
        })
    };
    let episode_col = need("episode")?;
    let state_cols = cols
        .states
        .iter()
        .map(|n| need(n))
        .collect::<Result<Vec<_>>>()?;
    let action_cols = cols
        .actions
        .iter()
        .map(|n| need(n))
        .collect::<Result<Vec<_>>>()?;
    let reward_col = need("reward")?;
    let next_cols = cols
        .states
        .iter()
        .map(|n| need(&format!("next_{n}")))
        .collect::<Result<Vec<_>>>()?;
    let step_col = index.get("step").copied();
    let (terminated_col, truncated_col) = match (
        index.get("terminated").copied(),
        index.get("terminal").copied(),
    ) {
        (Some(t), _) => (t, index.get("truncated").copied()),
        (None, Some(t)) => (t, index.get("truncated").copied()),
        (None, None) => {
            return Err(bad(
                path,
                1,
                "terminated",
                format!(
                    "no column 'terminated' (expected {} in any order)",
                    expected()
                ),
            ))
        }
    };
    let mut used = vec![false; header.len()];
    for &c in state_cols
        .iter()
        .chain(&action_cols)
        .chain(&next_cols)
        .chain([episode_col, reward_col, terminated_col].iter())
        .chain(step_col.iter())
        .chain(truncated_col.iter())
    {
        used[c] = true;
    }
    let ignored = header
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(h, _)| h.clone())
        .collect();

    // Flexible, so that a short row is reported by the check below, naming its column.
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(bytes);
    let mut rows: Vec<Transition> = Vec::new();
    let (mut terminated, mut truncated) = (0, 0);
    let mut lines: Vec<u64> = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i as u64 + 2;
        let rec = rec.map_err(|e| bad(path, line, "?", e.to_string()))?;
        if rec.len() != header.len() {
            return Err(bad(
                path,
                line,
                &(rec.len() + 1).min(header.len()).to_string(),
                format!("expected {} fields, found {}", header.len(), rec.len()),
            ));
        }
        let at = |c: usize| {
            let name = header.get(c).map(String::as_str).unwrap_or("?");
            (
                rec.get(c).unwrap_or("").trim(),
                format!("{} ({name})", c + 1),
            )
        };
        let num = |c: usize| -> Result<f64> {
            let (field, column) = at(c);
            let v: f64 = field
                .parse()
                .map_err(|_| bad(path, line, &column, format!("'{field}' is not a number")))?;
            if !v.is_finite() {
                return Err(bad(path, line, &column, format!("'{field}' is not finite")));
            }
            Ok(v)
        };
        let count = |c: usize| -> Result<u32> {
            let (field, column) = at(c);
            // Tools that write every column as a float write episode 3 as "3.0".
            let v: f64 = field.parse().unwrap_or(f64::NAN);
            if v.fract() == 0.0 && (0.0..=u32::MAX as f64).contains(&v) {
                Ok(v as u32)
            } else {
                Err(bad(
                    path,
                    line,
                    &column,
                    format!("'{field}' is not a non-negative integer"),
                ))
            }
        };
        let flag = |c: usize| -> Result<bool> {
            let (field, column) = at(c);
            match field {
                "0" | "0.0" | "false" | "False" | "FALSE" => Ok(false),
                "1" | "1.0" | "true" | "True" | "TRUE" => Ok(true),
                _ => Err(bad(path, line, &column, format!("'{field}' is not 0 or 1"))),
            }
        };
        let episode = count(episode_col)?;
        let step = match step_col {
            Some(c) => count(c)?,
            None => rows
                .last()
                .filter(|r| r.episode == episode)
                .map_or(0, |r| r.step.saturating_add(1)),
        };
        let state = state_cols
            .iter()
            .map(|&c| num(c))
            .collect::<Result<Vec<_>>>()?;
        let action = action_cols
            .iter()
            .map(|&c| num(c))
            .collect::<Result<Vec<_>>>()?;
        if let Some(p) = problem {
            for ((a, v), &c) in p.actions.iter().zip(&action).zip(&action_cols) {
                if *v < a.range[0] || *v > a.range[1] {
                    return Err(bad(
                        path,
                        line,
                        &at(c).1,
                        format!(
                            "action {v} is outside the spec's range [{}, {}]",
                            a.range[0], a.range[1]
                        ),
                    ));
                }
            }
        }
        let reward = num(reward_col)?;
        let next = next_cols
            .iter()
            .map(|&c| num(c))
            .collect::<Result<Vec<_>>>()?;
        let terminal = flag(terminated_col)?;
        let cut = match truncated_col {
            Some(c) => flag(c)?,
            None => false,
        };
        if terminal && cut {
            return Err(bad(
                path,
                line,
                &at(terminated_col).1,
                "the row is both terminated and truncated: an episode ends one way".into(),
            ));
        }
        terminated += usize::from(terminal);
        truncated += usize::from(cut);
        rows.push(Transition {
            episode,
            step,
            state,
            action,
            reward,
            next,
            terminal,
            truncated: cut,
        });
        lines.push(line);
    }
    if rows.is_empty() {
        return Err(bad(
            path,
            2,
            "1",
            "no transitions: the file has a header but no rows".into(),
        ));
    }
    let mut discontinuities = 0;
    let mut first_discontinuity = None;
    for (k, pair) in rows.windows(2).enumerate() {
        let [a, b] = pair else { continue };
        if a.episode != b.episode || a.terminal || a.truncated {
            continue;
        }
        let same = a
            .next
            .iter()
            .zip(&b.state)
            .all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + x.abs()));
        if !same {
            discontinuities += 1;
            first_discontinuity = first_discontinuity.or(lines.get(k).copied());
        }
    }
    let mut ids: Vec<u32> = rows.iter().map(|r| r.episode).collect();
    ids.sort_unstable();
    ids.dedup();
    let samples = Samples {
        state_dim: cols.states.len(),
        action_dim: cols.actions.len(),
        rows,
    };
    samples.validate()?;
    Ok(Logged {
        samples,
        episodes: ids.len(),
        terminated,
        truncated,
        discontinuities,
        first_discontinuity,
        ignored,
        numbered: is_numbered,
    })
}

/// How one variable's data lie against the spec's bounds.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct VariableCoverage {
    /// The variable.
    pub name: String,
    /// The spec's bounds (states) or range (actions).
    pub bounds: [f64; 2],
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// The 5%, 25%, 50%, 75% and 95% quantiles.
    pub quantiles: [f64; 5],
    /// Share of values outside the bounds.
    pub outside: f64,
    /// Values in each of [`COVERAGE_BINS`] equal bins over the bounds (values outside
    /// are not counted).
    pub bins: Vec<u64>,
}

/// Bins of [`VariableCoverage::bins`].
pub const COVERAGE_BINS: usize = 16;

/// What a batch learner needs to know about logged data, against a problem.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Coverage {
    /// Transitions.
    pub rows: usize,
    /// Episodes.
    pub episodes: usize,
    /// Terminated transitions.
    pub terminated: usize,
    /// Truncated transitions.
    pub truncated: usize,
    /// Each state variable (over `s`, not `s'`).
    pub states: Vec<VariableCoverage>,
    /// Each action variable.
    pub actions: Vec<VariableCoverage>,
    /// Share of the action grid's points (per variable) that the data visit, up to
    /// 4,096 points per variable.
    pub grid_visited: Vec<f64>,
}

impl Coverage {
    /// The coverage of `logged` against `problem`.
    pub fn of(logged: &Logged, problem: &Problem) -> Coverage {
        let rows = &logged.samples.rows;
        let states = problem
            .states
            .iter()
            .enumerate()
            .map(|(i, s)| coverage(&s.name, s.bounds, rows.iter().map(|r| r.state[i])))
            .collect();
        let actions = problem
            .actions
            .iter()
            .enumerate()
            .map(|(i, a)| coverage(&a.name, a.range, rows.iter().map(|r| r.action[i])))
            .collect();
        let grid_visited = problem
            .actions
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let points = (1u64 << a.bits.min(12)) as usize;
                let [lo, hi] = a.range;
                let mut seen = vec![false; points];
                for r in rows {
                    let u = (r.action[i] - lo) / (hi - lo) * (points - 1) as f64;
                    if let Some(s) =
                        seen.get_mut(u.round().clamp(0.0, (points - 1) as f64) as usize)
                    {
                        *s = true;
                    }
                }
                seen.iter().filter(|&&s| s).count() as f64 / points as f64
            })
            .collect();
        Coverage {
            rows: rows.len(),
            episodes: logged.episodes,
            terminated: logged.terminated,
            truncated: logged.truncated,
            states,
            actions,
            grid_visited,
        }
    }

    /// Warnings about coverage: variables with data outside the bounds, or bounds the
    /// data leave mostly empty.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        for v in self.states.iter().chain(&self.actions) {
            if v.outside > 0.0 {
                w.push(format!(
                    "{}: {:.1}% of the samples lie outside the spec's bounds [{}, {}] (min {}, max {})",
                    v.name,
                    100.0 * v.outside,
                    v.bounds[0],
                    v.bounds[1],
                    v.min,
                    v.max
                ));
            }
            let empty = v.bins.iter().filter(|&&b| b == 0).count();
            if empty * 2 > v.bins.len() {
                w.push(format!(
                    "{}: {empty} of {} bins over [{}, {}] hold no sample: the data do not cover what the spec declares",
                    v.name,
                    v.bins.len(),
                    v.bounds[0],
                    v.bounds[1]
                ));
            }
        }
        w
    }
}

fn coverage(name: &str, bounds: [f64; 2], values: impl Iterator<Item = f64>) -> VariableCoverage {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    let n = v.len().max(1);
    let q = |p: f64| {
        v.get(((n - 1) as f64 * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let [lo, hi] = bounds;
    let outside = v.iter().filter(|&&x| x < lo || x > hi).count() as f64 / n as f64;
    let mut bins = vec![0u64; COVERAGE_BINS];
    for &x in &v {
        if (lo..=hi).contains(&x) {
            let k = (((x - lo) / (hi - lo)) * COVERAGE_BINS as f64) as usize;
            bins[k.min(COVERAGE_BINS - 1)] += 1;
        }
    }
    VariableCoverage {
        name: name.to_string(),
        bounds,
        min: v.first().copied().unwrap_or(f64::NAN),
        max: v.last().copied().unwrap_or(f64::NAN),
        quantiles: [q(0.05), q(0.25), q(0.5), q(0.75), q(0.95)],
        outside,
        bins,
    }
}
