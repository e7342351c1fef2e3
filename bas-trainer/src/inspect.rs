//! `bas-trainer inspect`: everything a blob holds, for people and for tools.

use bas_runtime::{Basis, ControllerKind, Policy, Skew};

use crate::deploy::{Footprint, PARTS};
use serde_json::{json, Value};

/// The blob as JSON: controller, domain, discount, action spaces, math kernel, the basis
/// in full (RBF normalisation, every centre in order, sigma, kernel, constant; polynomial
/// exponents; tree nodes) and the weights as one array per decision block, in the
/// runtime's order.
pub fn to_json(policy: &Policy<'_>, blob_len: usize) -> Value {
    let spec = policy.to_spec();
    let actions: Vec<Value> = policy
        .actions()
        .iter()
        .map(|a| {
            let skew = match a.skew() {
                Skew::Linear => json!({"kind": "linear"}),
                Skew::Power(p) => json!({"kind": "power", "exponent": p}),
                Skew::Table(t) => json!({"kind": "table", "knots": t.iter().collect::<Vec<_>>()}),
            };
            json!({"lo": a.lo(), "hi": a.hi(), "bits": a.bits(), "levels": a.levels(), "skew": skew})
        })
        .collect();
    let normalisation: Vec<Value> = (0..policy.inputs())
        .filter_map(|i| policy.normalisation(i))
        .map(|(o, s)| json!({"offset": o, "scale": s}))
        .collect();
    let basis = match policy.basis() {
        Basis::Rbf(r) => {
            let mut levels = Vec::new();
            let mut start = 0;
            for &c in r.counts() {
                levels.push(
                    r.levels()
                        .sub(start, c as usize)
                        .iter()
                        .collect::<Vec<f32>>(),
                );
                start += c as usize;
            }
            // Every centre in the runtime's order: the last input varies fastest.
            let mut centres: Vec<Vec<f32>> = vec![vec![]];
            for l in &levels {
                centres = centres
                    .into_iter()
                    .flat_map(|c| {
                        l.iter().map(move |&v| {
                            let mut c = c.clone();
                            c.push(v);
                            c
                        })
                    })
                    .collect();
            }
            json!({
                "kind": "rbf",
                "constant": r.constant(),
                "kernel": r.kernel(),
                "sigma": r.sigma(),
                "levels": levels,
                "centres": centres,
                "features": policy.basis().features(),
            })
        }
        Basis::Poly(p) => json!({
            "kind": "poly",
            "inputs": p.inputs(),
            "monomials": p.exponents().chunks_exact(p.inputs().max(1)).collect::<Vec<_>>(),
            "features": policy.basis().features(),
        }),
        Basis::Trees(t) => json!({
            "kind": "trees",
            "inputs": t.inputs(),
            "trees_per_block": t.trees_per_block(),
            "nodes": t.node_count(),
            "roots": t.roots().iter().collect::<Vec<_>>(),
            "node_list": (0..t.node_count()).map(|i| {
                let n = t.node(i);
                if n.feature == bas_runtime::basis::LEAF {
                    json!({"leaf": n.value})
                } else {
                    json!({"feature": n.feature, "threshold": n.value, "right": n.right})
                }
            }).collect::<Vec<_>>(),
        }),
        Basis::CompactTrees(t) => json!({
            "kind": "compact-trees",
            "inputs": t.inputs(),
            "trees_per_block": t.trees_per_block(),
            "splits": t.split_count(),
            "leaves": t.leaf_count(),
            "index_bytes": t.index_bytes(),
            "leaf_code": format!("{:?}", t.leaf_code()),
            "grid": (0..t.inputs()).map(|i| json!({"lo": t.grid().get(2 * i), "step": t.grid().get(2 * i + 1)})).collect::<Vec<_>>(),
            "roots": t.roots().iter().collect::<Vec<_>>(),
        }),
    };
    let nf = policy.basis().features().max(1);
    let weights: Vec<Vec<f32>> = if policy.weights().is_empty() {
        vec![]
    } else {
        (0..policy.blocks())
            .map(|b| policy.weights().sub(b * nf, nf).iter().collect())
            .collect()
    };
    let controller = match *policy.controller() {
        ControllerKind::Bas => json!({"kind": "bas", "blocks": policy.blocks()}),
        ControllerKind::BasSequential => {
            json!({"kind": "bas-sequential", "blocks": policy.blocks()})
        }
        ControllerKind::BasLevels => {
            json!({"kind": "bas-levels", "blocks": policy.blocks(),
                   "blocks_per_level": 1usize << policy.actions().len()})
        }
        ControllerKind::Discrete { .. } => {
            json!({"kind": "discrete", "actions": match &spec.controller {
                bas_runtime::ControllerSpec::Discrete { actions } => actions.clone(),
                _ => vec![],
            }})
        }
        ControllerKind::Exhaustive { per_dim } => json!({"kind": "exhaustive", "per_dim": per_dim}),
        ControllerKind::Aam {
            factor,
            initial_step,
            min_step,
            max_step,
        } => {
            json!({"kind": "aam", "factor": factor, "initial_step": initial_step, "min_step": min_step, "max_step": max_step})
        }
    };
    let fw = Footprint::of(policy, blob_len);
    json!({
        "format_version": policy.format_version(),
        "blob_bytes": blob_len,
        "firmware": {
            "controller_ram_bytes": fw.controller_ram_bytes,
            "decide_stack_bound_bytes": fw.stack_bytes,
            "full_decision_queries": fw.queries,
            "worst_case_instructions": fw.instructions,
            "worst_case_cycles": fw.cycles,
        },
        "parts": PARTS.iter().map(|p| json!({
            "part": p.name,
            "flash": fw.fits_flash(p),
            "ram": fw.fits_ram(p),
            "decision_seconds": fw.decision_seconds(p),
        })).collect::<Vec<_>>(),
        "domain": policy.domain(),
        "controller": controller,
        "gamma": policy.discount(),
        "state_dim": policy.state_dim(),
        "math_kernel": policy.kernel(),
        "actions": actions,
        "inputs": policy.inputs(),
        "normalisation": normalisation,
        "basis": basis,
        "weights": weights,
    })
}

/// A short human summary.
pub fn summary(policy: &Policy<'_>, blob_len: usize) -> String {
    let mut s = String::new();
    let actions: Vec<String> = policy
        .actions()
        .iter()
        .map(|a| format!("[{}, {}] at {} bits", a.lo(), a.hi(), a.bits()))
        .collect();
    s.push_str(&format!(
        "domain {}\ncontroller {}\nactions {}\ngamma {}\nmath kernel {}\nbasis {} with {} inputs, {} features, {} blocks\nblob {} bytes (format version {})",
        policy.domain(),
        policy.controller().name(),
        actions.join(", "),
        policy.discount(),
        policy.kernel().name(),
        policy.basis().name(),
        policy.inputs(),
        policy.basis().features(),
        policy.blocks(),
        blob_len,
        policy.format_version()
    ));
    let fw = Footprint::of(policy, blob_len);
    s.push_str(&format!(
        "\non a Cortex-M4F: {} bytes of flash for the blob, {} B of RAM for the Controller, at most {} B of stack in decide; a complete decision ({} queries) at most {} instructions and {} cycles (cost model, 2 cycles per instruction)",
        blob_len, fw.controller_ram_bytes, fw.stack_bytes, fw.queries, fw.instructions, fw.cycles
    ));
    for p in PARTS {
        let (flash, ram) = (fw.fits_flash(p), fw.fits_ram(p));
        s.push_str(&format!(
            "\n{} ({} KiB flash, {} KiB RAM, {} MHz): {}; a complete decision in {:.3} ms",
            p.name,
            p.flash_bytes >> 10,
            p.ram_bytes >> 10,
            p.clock_hz / 1_000_000,
            match (flash, ram) {
                (true, true) => "fits beside 64 KiB of firmware",
                (false, true) => "the blob and 64 KiB of firmware exceed its flash",
                (true, false) => "the controller and its stack exceed its RAM",
                (false, false) => "exceeds its flash and its RAM",
            },
            1e3 * fw.decision_seconds(p)
        ));
    }
    s
}
