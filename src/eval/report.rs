//! Aggregating per-object results into the paper's Table I and per-family breakdowns, as
//! Markdown and JSON.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use super::metrics::PairJudgement;
use super::Method;

/// One object planned by one method, judged on its mesh.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectResult {
    /// Library family.
    pub family: String,
    /// Library seed.
    pub seed: u64,
    /// The planner.
    pub method: Method,
    /// Points in the object cloud planned on.
    pub cloud_points: usize,
    /// Single-arm grasps the sampler found, per arm.
    pub single_grasps: [usize; 2],
    /// Candidate pairs the sampler produced (before verification).
    pub candidates: usize,
    /// Seconds the sampler took (the raw output's latency).
    pub sample_time: f64,
    /// Seconds sampling plus verification and ranking took (the published output's latency).
    pub plan_time: f64,
    /// A seeded random sample of the candidates (at most `--pairs`), judged on the mesh.
    pub raw: Vec<PairJudgement>,
    /// Diffusion only: a seeded random sample (at most `--pairs`) of the sampled pairs whose
    /// two grasps passed the single-grasp checks after the snap (what the pair tests see, as
    /// the other methods' raw pairs are), judged on the mesh.
    pub snapped: Option<Vec<PairJudgement>>,
    /// The published top_k, judged on the mesh.
    pub published: Vec<PairJudgement>,
    /// Times its weight each published pair holds on the cloud it was planned on (the
    /// pipeline's own wrench test), beside `published[i].load_factor` on the mesh.
    pub published_cloud_load: Vec<f64>,
    /// Pairs the grippers would hold but the arms cannot carry, in the pipeline's own test.
    pub pairs_refused: usize,
    /// Of those, the pairs each arm's payload alone refuses.
    pub refused_by: [usize; 2],
    /// Why nothing was published (the stage that emptied the pool); None with pairs.
    pub why_empty: Option<String>,
    /// Diversity of the judged raw sample, m.
    pub raw_diversity: Option<f64>,
    /// Diversity of the published pairs, m.
    pub published_diversity: Option<f64>,
}

/// Which output of a planner a row describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Output {
    /// Candidate pairs before verification.
    Raw,
    /// Diffusion: the sampled pairs after the single-grasp checks and the snap.
    Snapped,
    /// The published top_k after verification.
    Published,
}

impl Output {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Output::Raw => "raw",
            Output::Snapped => "snapped",
            Output::Published => "published",
        }
    }
}

/// One row of the table: a method's output over a set of objects.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The planner.
    pub method: Method,
    /// Raw or published.
    pub output: Output,
    /// Family, for the per-family breakdown (None in the overall table).
    pub family: Option<String>,
    /// Objects planned on.
    pub objects: usize,
    /// Objects with at least one pair in this output.
    pub objects_with_pairs: usize,
    /// Pairs judged.
    pub pairs: usize,
    /// Share of pairs whose mesh contacts pass the wrench test at the report's load (None
    /// without pairs).
    pub fce: Option<f64>,
    /// The same at the planned mass with the cell's limits.
    pub fce_cell: Option<f64>,
    /// Share of pairs the physics lift held.
    pub gsr: Option<f64>,
    /// Share of pairs with a gripper-mesh or gripper-gripper collision.
    pub gcr: Option<f64>,
    /// Share of pairs where both grippers close on the mesh with both pads.
    pub contact: Option<f64>,
    /// Share of pairs with all four fingers on the object in the physics trial.
    pub four_fingers: Option<f64>,
    /// Share of pairs whose approach from the pre-grasp runs into the mesh.
    pub approach_collision: Option<f64>,
    /// Median and largest difference between stated jaw widths and where the pads stop on the
    /// mesh, m (pairs with contact and stated widths).
    pub width_error: Option<[f64; 2]>,
    /// Pairs the arms' payloads refused over these objects (the pipeline's test, before the
    /// output), and of those each arm's alone.
    pub pairs_refused: usize,
    pub refused_by: [usize; 2],
    /// Median latency per object, s.
    pub latency_median: f64,
    /// 95th percentile latency per object, s.
    pub latency_p95: f64,
    /// Mean diversity over the objects with two or more pairs, m.
    pub diversity: Option<f64>,
}

/// The `q` quantile (0..=1) of `values` by the nearest-rank rule; 0 for none.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = (q * v.len() as f64).ceil().max(1.0) as usize;
    v[rank.min(v.len()) - 1]
}

fn share(judged: &[&PairJudgement], f: impl Fn(&PairJudgement) -> bool) -> Option<f64> {
    (!judged.is_empty()).then(|| judged.iter().filter(|j| f(j)).count() as f64 / judged.len() as f64)
}

/// The row of `output` over `results` (all of one method).
pub fn row(method: Method, output: Output, family: Option<String>, results: &[&ObjectResult]) -> Row {
    let judged: Vec<&PairJudgement> = results
        .iter()
        .flat_map(|r| match output {
            Output::Raw => r.raw.iter(),
            Output::Snapped => r.snapped.as_deref().unwrap_or_default().iter(),
            Output::Published => r.published.iter(),
        })
        .collect();
    let latencies: Vec<f64> = results
        .iter()
        .map(|r| match output {
            Output::Raw | Output::Snapped => r.sample_time,
            Output::Published => r.plan_time,
        })
        .collect();
    let diversities: Vec<f64> = results
        .iter()
        .filter_map(|r| match output {
            Output::Raw => r.raw_diversity,
            Output::Snapped => None,
            Output::Published => r.published_diversity,
        })
        .collect();
    let with_pairs = results
        .iter()
        .filter(|r| match output {
            Output::Raw => !r.raw.is_empty(),
            Output::Snapped => r.snapped.as_ref().is_some_and(|s| !s.is_empty()),
            Output::Published => !r.published.is_empty(),
        })
        .count();
    Row {
        method,
        output,
        family,
        objects: results.len(),
        objects_with_pairs: with_pairs,
        pairs: judged.len(),
        fce: share(&judged, |j| j.force_closure),
        fce_cell: share(&judged, |j| j.cell_force_closure),
        gsr: share(&judged, |j| j.success),
        gcr: share(&judged, |j| j.collision),
        contact: share(&judged, |j| j.contact),
        four_fingers: share(&judged, |j| j.fingers_on_object),
        approach_collision: share(&judged, |j| !j.approach_clear),
        width_error: {
            let errors: Vec<f64> = judged.iter().filter_map(|j| j.width_error).collect();
            (!errors.is_empty()).then(|| [quantile(&errors, 0.5), quantile(&errors, 1.0)])
        },
        pairs_refused: results.iter().map(|r| r.pairs_refused).sum(),
        refused_by: [0, 1].map(|k| results.iter().map(|r| r.refused_by[k]).sum()),
        latency_median: quantile(&latencies, 0.5),
        latency_p95: quantile(&latencies, 0.95),
        diversity: (!diversities.is_empty())
            .then(|| diversities.iter().sum::<f64>() / diversities.len() as f64),
    }
}

/// The outputs a method has rows for: raw, snapped (diffusion), published.
fn outputs(results: &[&ObjectResult]) -> Vec<Output> {
    if results.iter().any(|r| r.snapped.is_some()) {
        vec![Output::Raw, Output::Snapped, Output::Published]
    } else {
        vec![Output::Raw, Output::Published]
    }
}

/// The overall rows (per method, raw, snapped for diffusion, then published) and the
/// per-family rows.
pub fn tables(results: &[ObjectResult]) -> (Vec<Row>, Vec<Row>) {
    let mut methods: Vec<Method> = results.iter().map(|r| r.method).collect();
    methods.dedup();
    methods.sort();
    methods.dedup();
    let mut overall = Vec::new();
    let mut per_family = Vec::new();
    for &m in &methods {
        let of_method: Vec<&ObjectResult> = results.iter().filter(|r| r.method == m).collect();
        for output in outputs(&of_method) {
            overall.push(row(m, output, None, &of_method));
        }
        let mut by_family: BTreeMap<&str, Vec<&ObjectResult>> = BTreeMap::new();
        for r in &of_method {
            by_family.entry(r.family.as_str()).or_default().push(r);
        }
        for (family, rs) in by_family {
            for output in outputs(&rs) {
                per_family.push(row(m, output, Some(family.to_owned()), &rs));
            }
        }
    }
    (overall, per_family)
}

fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{:.1}", 100.0 * x))
}

/// The Markdown report: Table I (FCE, GSR, GCR, contact rate in %, latency, diversity) raw and
/// published, then the per-family breakdown.
pub fn markdown(title: &str, overall: &[Row], per_family: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "## {title}\n");
    let _ = writeln!(
        s,
        "| method | output | objects (with pairs) | pairs | FCE % | FCE cell % | GSR % | GCR % | contact % | 4 fingers % | approach hit % | width error median / max mm | payload refused (arm 1, arm 2) | latency median s | latency p95 s | diversity m |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in overall {
        let _ = writeln!(
            s,
            "| {} | {} | {} ({}) | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} ({}, {}) | {:.3} | {:.3} | {} |",
            r.method.name(),
            r.output.name(),
            r.objects,
            r.objects_with_pairs,
            r.pairs,
            pct(r.fce),
            pct(r.fce_cell),
            pct(r.gsr),
            pct(r.gcr),
            pct(r.contact),
            pct(r.four_fingers),
            pct(r.approach_collision),
            r.width_error
                .map_or("-".into(), |[m, x]| format!("{:.1} / {:.1}", 1e3 * m, 1e3 * x)),
            r.pairs_refused,
            r.refused_by[0],
            r.refused_by[1],
            r.latency_median,
            r.latency_p95,
            r.diversity.map_or("-".into(), |d| format!("{d:.3}")),
        );
    }
    let _ = writeln!(s, "\n### Per family\n");
    let _ = writeln!(
        s,
        "| family | method | output | objects (with pairs) | pairs | FCE % | FCE cell % | GSR % | GCR % | contact % | 4 fingers % | approach hit % |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in per_family {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} ({}) | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.family.as_deref().unwrap_or("-"),
            r.method.name(),
            r.output.name(),
            r.objects,
            r.objects_with_pairs,
            r.pairs,
            pct(r.fce),
            pct(r.fce_cell),
            pct(r.gsr),
            pct(r.gcr),
            pct(r.contact),
            pct(r.four_fingers),
            pct(r.approach_collision),
        );
    }
    s
}

/// The objects a method published nothing for, each with the stage that emptied its pool.
pub fn reasons_markdown(results: &[ObjectResult]) -> String {
    let mut s = String::new();
    let empty: Vec<&ObjectResult> = results.iter().filter(|r| r.why_empty.is_some()).collect();
    if empty.is_empty() {
        return s;
    }
    let _ = writeln!(s, "\n### Objects without pairs\n");
    let _ = writeln!(s, "| family | seed | method | why |");
    let _ = writeln!(s, "|---|---|---|---|");
    for r in empty {
        let why = r.why_empty.as_deref().unwrap_or_default().replace('|', "/");
        let _ = writeln!(s, "| {} | {} | {} | {why} |", r.family, r.seed, r.method.name());
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let v = [5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.95), 5.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&[], 0.5), 0.0);
    }
}
