//! Aggregating per-object results into the paper's Table I and per-family breakdowns, as
//! Markdown and JSON, and the stamped results.md, results.json and figures `--out` writes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;
use sha2::{Digest, Sha256};

use super::metrics::PairJudgement;
use super::plots::{self, Figure};
use super::{EvalError, EvalReport, Method};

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
    /// output) ...
    pub pairs_refused: usize,
    /// ... and of those, each arm's alone (first arm, second arm).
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

/// What reproduces a report: when, from which commit, by which command, with which
/// configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stamp {
    /// The day the report was written, UTC, as YYYY-MM-DD.
    pub date: String,
    /// `git rev-parse --short HEAD` where the command ran, "-dirty" after it when tracked files
    /// differ from it; "unknown" without git or a repository.
    pub commit: String,
    /// The command line, the program by its file name.
    pub command: String,
    /// The configuration file, as given.
    pub config: PathBuf,
    /// The first 12 hex digits of the configuration file's SHA-256 (None: unreadable).
    pub config_sha256: Option<String>,
}

impl Stamp {
    /// This process's stamp: today, the repository it runs in, its arguments, `config`.
    ///
    /// The commit is asked of git at run time rather than captured by a build script, so it
    /// names the checkout the report was made in even when the binary was built before the
    /// last commit, and the build stays free of a script that would rerun on every commit.
    pub fn now(config: &Path) -> Stamp {
        let secs = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Stamp {
            date: utc_date(secs),
            commit: git_commit().unwrap_or_else(|| "unknown".into()),
            command: command_line(std::env::args()),
            config: config.to_path_buf(),
            config_sha256: std::fs::read(config).ok().map(|bytes| {
                Sha256::digest(bytes)[..6]
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect()
            }),
        }
    }
}

/// The civil date (proleptic Gregorian, UTC) `secs` after the Unix epoch, YYYY-MM-DD: the date
/// part of the RFC 3339 stamp the calibration writes.
fn utc_date(secs: u64) -> String {
    let stamp = crate::calib::calibrate::rfc3339(secs as i64);
    stamp[..10].to_string()
}

/// The short commit of the repository the process runs in, marked dirty when tracked files
/// changed; None without git or outside a repository.
fn git_commit() -> Option<String> {
    let git = |args: &[&str]| {
        let out = std::process::Command::new("git").args(args).output().ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
    };
    let head = git(&["rev-parse", "--short", "HEAD"]).filter(|h| !h.is_empty())?;
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    Some(if dirty { head + "-dirty" } else { head })
}

/// `args` as one shell line: the program by its file name, arguments quoted where a shell
/// would split or expand them.
fn command_line(args: impl IntoIterator<Item = String>) -> String {
    let quote = |a: String| {
        let plain = |c: char| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c);
        if !a.is_empty() && a.chars().all(plain) {
            a
        } else {
            format!("'{}'", a.replace('\'', r"'\''"))
        }
    };
    args.into_iter()
        .enumerate()
        .map(|(i, a)| match Path::new(&a).file_name() {
            Some(name) if i == 0 => quote(name.to_string_lossy().into_owned()),
            _ => quote(a),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// results.md: the stamp, the figures written beside it, then the tables.
pub fn document(report: &EvalReport, stamp: &Stamp, figures: &[Figure]) -> String {
    let mut s = String::from("# Evaluation results\n\n");
    let _ = writeln!(
        s,
        "Written by `dagdiff eval`; run the command again rather than edit it.\n"
    );
    let _ = writeln!(s, "| | |\n|---|---|");
    let _ = writeln!(s, "| date (UTC) | {} |", stamp.date);
    let _ = writeln!(s, "| commit | {} |", stamp.commit);
    let _ = writeln!(s, "| command | `{}` |", stamp.command.replace('|', "\\|"));
    let sha = stamp
        .config_sha256
        .as_deref()
        .map_or(String::new(), |h| format!(" (sha256 {h})"));
    let _ = writeln!(s, "| config | `{}`{sha} |", stamp.config.display());
    if !figures.is_empty() {
        let _ = writeln!(s, "\n## Figures\n");
        for f in figures {
            let _ = writeln!(s, "![{}]({})\n", f.title, f.file);
            if !f.note.is_empty() {
                let _ = writeln!(s, "{}\n", f.note);
            }
        }
    }
    s.push('\n');
    s + &report.to_markdown()
}

/// results.json: the report with its stamp.
#[derive(Serialize)]
struct StampedReport<'a> {
    stamp: &'a Stamp,
    #[serde(flatten)]
    report: &'a EvalReport,
}

/// What [`write_report`] made: the two documents the command prints, and the figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// results.md.
    pub markdown: String,
    /// results.json.
    pub json: String,
    /// The figures results.md links (none without an output folder).
    pub figures: Vec<Figure>,
}

/// Writes results.md, results.json and the figures results.md links into `out`, when given,
/// and returns what it wrote (without `out`, the documents alone, without figures).
pub fn write_report(report: &EvalReport, stamp: &Stamp, out: Option<&Path>) -> Result<Written, EvalError> {
    let json = serde_json::to_string_pretty(&StampedReport { stamp, report })?;
    let Some(dir) = out else {
        return Ok(Written {
            markdown: document(report, stamp, &[]),
            json,
            figures: Vec::new(),
        });
    };
    let io = |path: PathBuf| move |source| EvalError::Io { path, source };
    std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
    let figures = plots::figures(&report.per_family, &report.results)
        .map_err(|e| io(dir.to_path_buf())(std::io::Error::other(e)))?;
    for f in &figures {
        let path = dir.join(f.file);
        std::fs::write(&path, &f.png).map_err(io(path.clone()))?;
    }
    let markdown = document(report, stamp, &figures);
    let md = dir.join("results.md");
    std::fs::write(&md, &markdown).map_err(io(md.clone()))?;
    let js = dir.join("results.json");
    std::fs::write(&js, &json).map_err(io(js.clone()))?;
    Ok(Written {
        markdown,
        json,
        figures,
    })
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

    #[test]
    fn utc_dates_from_unix_seconds() {
        assert_eq!(utc_date(0), "1970-01-01");
        assert_eq!(utc_date(951_782_400), "2000-02-29");
        assert_eq!(utc_date(1_700_000_000), "2023-11-14");
        assert_eq!(utc_date(4_107_542_399), "2100-02-28");
    }

    #[test]
    fn the_command_line_names_the_program_and_quotes_what_a_shell_would_split() {
        let args = [
            "/work/target/release/dagdiff",
            "eval",
            "--out",
            "my results/",
            "it's",
        ];
        assert_eq!(
            command_line(args.map(String::from)),
            r"dagdiff eval --out 'my results/' 'it'\''s'"
        );
    }
}
