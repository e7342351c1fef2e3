//! `check`'s text report.

use std::fmt::Write;
use std::path::Path;

use bas_trainer::logged::{Coverage, Logged, VariableCoverage};

/// The coverage of `logged` as a table, one variable a row.
pub fn coverage(path: &Path, logged: &Logged, cov: &Coverage) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: {} transitions in {} episodes; {} terminated, {} truncated{}",
        path.display(),
        cov.rows,
        cov.episodes,
        cov.terminated,
        cov.truncated,
        if logged.numbered {
            " (columns matched by position: s0.., a0..)"
        } else {
            ""
        }
    );
    if !logged.ignored.is_empty() {
        let _ = writeln!(out, "ignored columns: {}", logged.ignored.join(", "));
    }
    let _ = writeln!(
        out,
        "{:<14} {:>21} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8}",
        "variable", "bounds", "min", "5%", "25%", "50%", "75%", "95%", "max", "outside"
    );
    let row = |out: &mut String, v: &VariableCoverage| {
        let q = v.quantiles;
        let _ = writeln!(
            out,
            "{:<14} {:>21} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>7.1}%",
            v.name,
            format!("[{}, {}]", v.bounds[0], v.bounds[1]),
            v.min,
            q[0],
            q[1],
            q[2],
            q[3],
            q[4],
            v.max,
            100.0 * v.outside
        );
    };
    for v in &cov.states {
        row(&mut out, v);
    }
    for (v, visited) in cov.actions.iter().zip(&cov.grid_visited) {
        row(&mut out, v);
        let _ = writeln!(
            out,
            "{:<14} visits {:.1}% of its action grid",
            "",
            100.0 * visited
        );
    }
    out
}

/// The greedy-path diagnosis as a table, one line per search level.
pub fn greedy_path(p: &bas_trainer::diagnose::PathReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "greedy search from {} states", p.states);
    let _ = writeln!(
        s,
        "{:>5} {:>12} {:>10} {:>10} {:>12} {:>8}",
        "level", "value", "gap", "noise", "gap < noise", "tied"
    );
    for l in &p.levels {
        let opt = |v: Option<f64>, pct: bool| match v {
            Some(x) if pct => format!("{:.0}%", 100.0 * x),
            Some(x) => format!("{x:.4}"),
            None => "-".into(),
        };
        let _ = writeln!(
            s,
            "{:>5} {:>12.4} {:>10.4} {:>10} {:>12} {:>8}",
            l.level,
            l.value,
            l.gap,
            opt(l.noise, false),
            opt(l.within_noise, true),
            opt(Some(l.ties), true)
        );
    }
    let spread: Vec<String> = p.action_spread.iter().map(|x| format!("{x:.3}")).collect();
    let _ = writeln!(
        s,
        "spread of the chosen actions (std / range; uniform 0.289): {}",
        spread.join(", ")
    );
    s
}
