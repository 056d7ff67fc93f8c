//! The thesis's claims as data: the table `claims.toml` (source, claim, thesis figure, kind of
//! test, bound, the metric it reads, note), and the one verdict rule over it.
//!
//! The code that measures a claim (the other modules of [`super`]) computes only our figures —
//! the value a bound reads, the paired tests of an ordering or trend, the proportions — as a
//! [`Measured`], and names the claim's row; [`judge`] takes the rest from the row and judges by
//! its kind. `formation reproduce`, `formation report --compare-thesis` and docs/CLAIMS.md
//! ([`markdown`]) all read this table, so a claim is read or added in one place.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use serde::Deserialize;

use super::{Claim, Verdict};
use crate::stats::{Bound, PAIRED_T, Proportion, Resolution};

/// The table, compiled in.
const TABLE: &str = include_str!("claims.toml");

/// The kind of test a claim is judged by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// Ours against the row's bound ([`Bound`]).
    Bound,
    /// A paired t over seeds on differences oriented so that the claim reads Δ > 0; every test
    /// must resolve on the thesis's side (plus the row's bound, if any).
    Ordering,
    /// The same test on a difference across an axis (M1 against ψ_b).
    Trend,
    /// The thesis's percentages inside our Wilson 95 % intervals.
    Proportion,
    /// A §7.3 flight figure: shown beside ours, never judged (L11088).
    Reference,
    /// A figure fixed by a configured constant set from the thesis: shown, never judged.
    Modelled,
}

impl Kind {
    /// The word the docs table prints.
    pub fn word(self) -> &'static str {
        match self {
            Kind::Bound => "bound",
            Kind::Ordering => "ordering",
            Kind::Trend => "trend",
            Kind::Proportion => "proportion",
            Kind::Reference => "reference",
            Kind::Modelled => "modelled",
        }
    }
}

/// One row of the table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimSpec {
    /// Stable key, named by the code that measures the claim.
    pub id: String,
    /// Where the thesis makes it.
    pub source: String,
    /// The claim in a few words (`{label}`: the dataset variant).
    pub claim: String,
    /// The thesis's figure, as printed.
    pub thesis: String,
    /// The test.
    pub kind: Kind,
    /// `"< x"`, `"≤ x"`, `"> x"`, `"≥ x"` or `"≈ x"`: the bound ours is judged by, if any.
    #[serde(default)]
    pub bound: Option<String>,
    /// Proportions: the names of the thesis's percentages, in the order of `thesis_pct`.
    #[serde(default)]
    pub of: Vec<String>,
    /// Proportions: the thesis's percentages.
    #[serde(default)]
    pub thesis_pct: Vec<f64>,
    /// What our figure is computed from.
    pub metric: String,
    /// The note column's template.
    pub note: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    phrases: BTreeMap<String, String>,
    claim: Vec<ClaimSpec>,
}

/// The table and its phrases, parsed and checked once.
#[derive(Debug)]
struct Parsed {
    phrases: BTreeMap<String, String>,
    rows: Vec<ClaimSpec>,
}

/// `"< 0.20"` → [`Bound::Below`]`(0.20)`, and likewise `≤`, `>`, `≈`.
pub fn parse_bound(s: &str) -> Result<Bound, String> {
    let s = s.trim();
    let (op, rest) = s
        .char_indices()
        .nth(1)
        .map_or((s, ""), |(i, _)| s.split_at(i));
    let x: f64 = rest
        .trim()
        .parse()
        .map_err(|_| format!("bound `{s}`: expected `< x`, `≤ x`, `> x` or `≈ x`"))?;
    if !x.is_finite() {
        return Err(format!("bound `{s}`: not a finite number"));
    }
    match op {
        "<" => Ok(Bound::Below(x)),
        "≤" => Ok(Bound::AtMost(x)),
        ">" => Ok(Bound::Above(x)),
        "≥" => Ok(Bound::AtLeast(x)),
        "≈" => Ok(Bound::About(x)),
        _ => Err(format!(
            "bound `{s}`: expected `< x`, `≤ x`, `> x` or `≈ x`"
        )),
    }
}

/// Parses and checks the table: unique ids, a bound that parses (and one on every `bound`
/// row), a percentage per name on proportions and on nothing else, known phrases.
fn parse(text: &str) -> Result<Parsed, String> {
    let f: File = toml::from_str(text).map_err(|e| format!("claims.toml: {e}"))?;
    let mut seen = std::collections::BTreeSet::new();
    for r in &f.claim {
        let err = |m: String| format!("claims.toml, claim `{}`: {m}", r.id);
        if !seen.insert(r.id.clone()) {
            return Err(err("id given twice".into()));
        }
        if let Some(b) = &r.bound {
            parse_bound(b).map_err(err)?;
        } else if r.kind == Kind::Bound {
            return Err(err("a `bound` claim needs `bound`".into()));
        }
        if (r.kind == Kind::Proportion) == r.of.is_empty() || r.of.len() != r.thesis_pct.len() {
            return Err(err(
                "`of` and `thesis_pct`, of equal length, on proportion claims only".into(),
            ));
        }
        if matches!(r.kind, Kind::Reference | Kind::Modelled) && r.bound.is_some() {
            return Err(err(
                "a reference or modelled claim is not judged: no `bound`".into(),
            ));
        }
    }
    Ok(Parsed {
        phrases: f.phrases,
        rows: f.claim,
    })
}

fn parsed() -> &'static Parsed {
    static P: OnceLock<Parsed> = OnceLock::new();
    // The table is compiled in and checked by this crate's tests, so a failure here is a
    // defect of the build, not of any input.
    P.get_or_init(|| parse(TABLE).unwrap_or_else(|e| panic!("{e}")))
}

/// Every claim, in the table's order.
pub fn table() -> &'static [ClaimSpec] {
    &parsed().rows
}

/// The row `id` (a defect of the code naming it when there is none; the tests check every id
/// the code names).
pub fn spec(id: &str) -> &'static ClaimSpec {
    table()
        .iter()
        .find(|r| r.id == id)
        .unwrap_or_else(|| panic!("claims.toml has no claim `{id}`"))
}

impl ClaimSpec {
    /// The row's bound, if any.
    pub fn bound(&self) -> Option<Bound> {
        self.bound
            .as_deref()
            .map(|b| parse_bound(b).expect("checked at parse"))
    }
}

/// Our side of one claim: the figure printed, and what the verdict reads.
#[derive(Clone, Debug, Default)]
pub struct Measured {
    ours: String,
    value: Option<f64>,
    tests: Vec<Resolution>,
    proportions: Vec<(String, Proportion)>,
    vars: Vec<(String, String)>,
    no_data: bool,
}

impl Measured {
    /// Our figure as printed.
    pub fn new(ours: impl Into<String>) -> Self {
        Self {
            ours: ours.into(),
            ..Default::default()
        }
    }

    /// The value the row's bound reads.
    pub fn value(mut self, v: f64) -> Self {
        self.value = Some(v);
        self
    }

    /// Tests that must all hold (the paired tests of an ordering or trend, or a further
    /// condition of a bound).
    pub fn tests(mut self, t: impl IntoIterator<Item = Resolution>) -> Self {
        self.tests.extend(t);
        self
    }

    /// One measured proportion, judged against the row's percentage of that name.
    pub fn proportion(mut self, name: &str, p: Proportion) -> Self {
        self.proportions.push((name.into(), p));
        self
    }

    /// Fills `{name}` in the row's claim and note.
    pub fn var(mut self, name: &str, value: impl Into<String>) -> Self {
        self.vars.push((name.into(), value.into()));
        self
    }

    /// The datasets hold nothing to test the claim on.
    pub fn no_data(mut self, none: bool) -> Self {
        self.no_data = none;
        self
    }
}

/// `text` with every `{name}` of `vars` replaced.
fn fill(text: &str, vars: &[(&str, String)]) -> String {
    let mut s = text.to_string();
    for (k, v) in vars {
        s = s.replace(&format!("{{{k}}}"), v);
    }
    s
}

/// The claim `id` with our side `m`: the row's texts, and the verdict its kind gives.
///
/// - reference, modelled: never judged;
/// - otherwise no data when `m` says so, else every test of `m`, every proportion against the
///   row's percentage (holds inside our Wilson interval) and the row's bound on `m`'s value,
///   combined by [`Resolution::all`]: reproduced when all hold, DIFFERS when any is reversed,
///   not resolved otherwise (and when there is no test at all).
pub fn judge(id: &str, m: Measured) -> Claim {
    let row = spec(id);
    let bound = row.bound();
    let verdict = match row.kind {
        Kind::Reference => Verdict::Reference,
        Kind::Modelled => Verdict::Modelled,
        _ if m.no_data => Verdict::NoData,
        _ => {
            let mut parts = m.tests.clone();
            parts.extend(
                m.proportions
                    .iter()
                    .map(|(name, p)| p.judge(pct(row, name) / 100.0)),
            );
            if let Some(b) = bound {
                parts.push(b.judge(m.value.unwrap_or(f64::NAN)));
            }
            Resolution::all(parts).into()
        }
    };
    let outside: Vec<&str> = m
        .proportions
        .iter()
        .filter(|(name, p)| p.judge(pct(row, name) / 100.0) != Resolution::Holds)
        .map(|(name, _)| name.as_str())
        .collect();
    let mut vars: Vec<(&str, String)> = vec![
        ("paired_t", PAIRED_T.to_string()),
        (
            "outside",
            if outside.is_empty() {
                String::new()
            } else {
                format!(
                    "; the thesis's value lies outside ours for {}",
                    outside.join(", ")
                )
            },
        ),
    ];
    if let Some(b) = bound {
        vars.push(("bound", b.describe()));
    }
    vars.extend(m.vars.iter().map(|(k, v)| (k.as_str(), v.clone())));
    vars.extend(
        parsed()
            .phrases
            .iter()
            .map(|(k, v)| (k.as_str(), v.clone())),
    );
    Claim {
        source: row.source.clone(),
        claim: fill(&row.claim, &vars),
        thesis: row.thesis.clone(),
        ours: m.ours,
        verdict,
        note: fill(&row.note, &vars),
    }
}

/// The row's percentage named `name` (a defect of the measuring code when there is none).
fn pct(row: &ClaimSpec, name: &str) -> f64 {
    row.of
        .iter()
        .position(|n| n == name)
        .map(|i| row.thesis_pct[i])
        .unwrap_or_else(|| panic!("claim `{}` has no thesis_pct for `{name}`", row.id))
}

/// The table as docs/CLAIMS.md prints it: one Markdown row per claim, the phrases filled in,
/// `{bound}` and `{paired_t}` as the report prints them, what the data fills as `{name}`.
pub fn markdown() -> String {
    let cell = |s: &str| s.replace('|', "\\|").replace('\n', " ");
    let mut out = String::from(
        "| id | source | claim | thesis | kind | bound | metric | note |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for r in table() {
        let mut vars: Vec<(&str, String)> = vec![("paired_t", PAIRED_T.to_string())];
        if let Some(b) = r.bound() {
            vars.push(("bound", b.describe()));
        }
        vars.extend(
            parsed()
                .phrases
                .iter()
                .map(|(k, v)| (k.as_str(), v.clone())),
        );
        let bound = match r.kind {
            Kind::Proportion => {
                r.of.iter()
                    .zip(&r.thesis_pct)
                    .map(|(n, p)| format!("{n} {p} %"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
            _ => r.bound.clone().unwrap_or_else(|| "-".into()),
        };
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} | {} | {} |\n",
            r.id,
            cell(&r.source),
            cell(&r.claim),
            cell(&r.thesis),
            r.kind.word(),
            cell(&bound),
            cell(&r.metric),
            cell(&fill(&r.note, &vars)),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_parses_and_its_checks_refuse_bad_rows() {
        assert!(table().len() >= 30, "{} claims", table().len());
        let row = |extra: &str| {
            format!(
                "[phrases]\n[[claim]]\nid = \"a\"\nsource = \"s\"\nclaim = \"c\"\nthesis = \"t\"\n\
                 metric = \"m\"\nnote = \"n\"\n{extra}"
            )
        };
        assert!(parse(&row("kind = \"bound\"\nbound = \"< 0.2\"")).is_ok());
        for (bad, says) in [
            ("kind = \"bound\"", "needs `bound`"),
            ("kind = \"bound\"\nbound = \"about 3\"", "expected"),
            ("kind = \"bound\"\nbound = \"< nan\"", "finite"),
            ("kind = \"proportion\"", "thesis_pct"),
            (
                "kind = \"proportion\"\nof = [\"VS\"]\nthesis_pct = [1.0, 2.0]",
                "equal length",
            ),
            ("kind = \"reference\"\nbound = \"< 1\"", "not judged"),
            ("kind = \"guess\"", "kind"),
            (
                "kind = \"bound\"\nbound = \"< 1\"\ncolour = \"red\"",
                "colour",
            ),
        ] {
            let e = parse(&row(bad))
                .err()
                .unwrap_or_else(|| panic!("{bad} accepted"));
            assert!(e.contains(says), "{bad}: {e}");
        }
        let twice = format!(
            "{}\n{}",
            row("kind = \"modelled\""),
            &row("kind = \"modelled\"")[10..]
        );
        assert!(parse(&twice).unwrap_err().contains("twice"));
    }

    #[test]
    fn bounds_parse_to_the_rule_the_report_prints() {
        assert_eq!(parse_bound("< 0.20"), Ok(Bound::Below(0.20)));
        assert_eq!(parse_bound("≤ 15"), Ok(Bound::AtMost(15.0)));
        assert_eq!(parse_bound("> 0.10"), Ok(Bound::Above(0.10)));
        assert_eq!(parse_bound("≈ 0.28"), Ok(Bound::About(0.28)));
        assert!(parse_bound("= 1").is_err());
        assert!(parse_bound("<").is_err());
    }

    #[test]
    fn the_verdict_follows_the_kind() {
        let holds = Resolution::Holds;
        // A bound: the value alone decides; no value is not resolved.
        assert_eq!(
            judge("ir_range", Measured::new("x").value(0.1)).verdict,
            Verdict::Reproduced
        );
        assert_eq!(
            judge("ir_range", Measured::new("x").value(0.3)).verdict,
            Verdict::Differs
        );
        assert_eq!(
            judge("ir_range", Measured::new("x")).verdict,
            Verdict::NotResolved
        );
        // An ordering with a bound: both must hold.
        let m = |v: f64, r| Measured::new("x").value(v).tests([r]);
        assert_eq!(
            judge("s723_vs_much_less", m(0.5, holds)).verdict,
            Verdict::Reproduced
        );
        assert_eq!(
            judge("s723_vs_much_less", m(0.9, holds)).verdict,
            Verdict::Differs
        );
        assert_eq!(
            judge("s723_vs_much_less", m(0.5, Resolution::Unresolved)).verdict,
            Verdict::NotResolved
        );
        // An ordering without tests cannot be resolved; no data says so.
        assert_eq!(
            judge("s2_vs_fails_less", Measured::new("x")).verdict,
            Verdict::NotResolved
        );
        assert_eq!(
            judge(
                "s2_bottleneck_both",
                Measured::new("x").tests([holds]).no_data(true)
            )
            .verdict,
            Verdict::NoData
        );
        // A proportion: the thesis's 25 % inside our interval, 41.5 % outside.
        let c = judge(
            "s2_m2",
            Measured::new("x")
                .proportion("VS", Proportion::new(3, 10))
                .proportion("LF", Proportion::new(0, 40))
                .var("label", "d"),
        );
        assert_eq!(c.verdict, Verdict::Differs);
        assert!(c.note.ends_with("outside ours for LF"), "{}", c.note);
        assert_eq!(c.claim, "Scenario 2 (d): M2 of VS vs LF");
        // Never judged, whatever the figures.
        let r = judge(
            "s731_range",
            Measured::new("x").tests([Resolution::Reversed]),
        );
        assert_eq!(r.verdict, Verdict::Reference);
        assert_eq!(
            judge("ir_delay", Measured::new("x")).verdict,
            Verdict::Modelled
        );
        // The templates are filled: bound rule, test name, phrases.
        let n = judge("camera_range_3m", Measured::new("x").value(0.1)).note;
        assert!(n.starts_with("bound: ours < 0.2; worst position's"), "{n}");
        assert!(n.ends_with("a calibration, not evidence"), "{n}");
        assert!(!n.contains('{'), "{n}");
    }

    /// Every id the measuring code names is a row, and every row is named by some code.
    #[test]
    fn the_code_and_the_table_name_the_same_claims() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/thesis");
        let mut code = String::new();
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "rs") && p.file_name().unwrap() != "claims.rs" {
                code.push_str(&std::fs::read_to_string(&p).unwrap());
            }
        }
        for r in table() {
            assert!(
                code.contains(&format!("\"{}\"", r.id)),
                "claims.toml's `{}` is measured by no code in src/thesis/",
                r.id
            );
        }
        for part in code.split("judge(\"").skip(1) {
            let id = &part[..part.find('"').unwrap()];
            assert!(
                table().iter().any(|r| r.id == id),
                "src/thesis/ judges `{id}`, which claims.toml does not hold"
            );
        }
    }

    /// docs/CLAIMS.md holds the table as [`markdown`] prints it (`UPDATE_DOCS=1` rewrites it).
    #[test]
    fn claims_doc_matches_the_table() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/CLAIMS.md");
        let doc = std::fs::read_to_string(&path).unwrap_or_default();
        let (begin, end) = (
            "<!-- claims table: begin -->\n",
            "<!-- claims table: end -->",
        );
        let table = markdown();
        let (Some(a), Some(b)) = (doc.find(begin), doc.find(end)) else {
            panic!("docs/CLAIMS.md lacks the markers `{begin}` … `{end}`");
        };
        let current = &doc[a + begin.len()..b];
        if current != table {
            if std::env::var_os("UPDATE_DOCS").is_some() {
                let new = format!("{}{begin}{table}{}", &doc[..a], &doc[b..]);
                std::fs::write(&path, new).unwrap();
            } else {
                panic!(
                    "docs/CLAIMS.md does not match claims.toml; regenerate it with \
                     `UPDATE_DOCS=1 cargo test --release -p analysis claims_doc`"
                );
            }
        }
    }
}
