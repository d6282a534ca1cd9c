//! The docs' numbers stay the numbers of the files they come from. docs/claims.tsv lists the
//! quantitative claims of the study's text: the document, the text exactly as it stands there
//! (whitespace aside), the committed result it comes from, the field (a JSON path into a
//! summary or timing, a row and column of a TSV or CSV, or an expression over such fields),
//! the value the text states and the tolerance of its rounding. A claim fails when its text
//! is no longer in its document (the number was edited without the table), when the file's
//! value leaves the stated one by more than the tolerance (the result was regenerated and
//! moved), or when the stated value is not in the quoted text (the table was edited alone).
//!
//! Field syntax (the header of docs/claims.tsv repeats it):
//! - a JSON path, `scenes[3].N_eps2.value`; a selector is an index, `*` (every element), a
//!   range `i:j` (elements i to j − 1) or `key=value&key=value` (the elements whose keys
//!   match: numbers compared as numbers);
//! - for a `.tsv` or `.csv` source, `ROW/COLUMN`, ROW a 0-based data row or `key=value&…`;
//! - `=EXPR`: arithmetic (`+ - * /`, parentheses) over numbers, `{REF}` (a field of the row's
//!   source) and `{FILE#REF}` (a field of another committed file), and the functions below.
//!   A `*` selector yields a list; arithmetic and the element-wise functions map over lists.
//!
//! Functions: `sqrt`, `abs` (element-wise); `rel(a, b)` = 100 (a/b − 1); `relerr(a, ea, b,
//! eb)` = 100 √(ea² + (a/b)² eb²)/b, the error of `rel`; `sig(a, ea, b, eb)` = (a − b)/√(ea² +
//! eb²); `to2(cpu, v, e)` = cpu (e/(0.02 v))², the CPU to a 2% error bar; the reductions
//! `min`, `max`, `mean`, `rms`, `sum`, `sumsq` (the sum of squares), `count`, over every
//! number of every argument; and `mdpool(alpha, k)`, `mdpool_all(alpha, k)`: the
//! inverse-variance pool of every committed MD run of the paper's sheared gas (d = 2,
//! N = 2000, n = 0.02, a = 6.32e-3) at α, k = 0 its N⟨ε²⟩, 1 that error, 2 its decay rate, 3
//! that error, 4 the number of runs pooled. `mdpool` pools the production runs (models,
//! paper-fig1, md-coverage, auto-sweep, flow-pictures); `mdpool_all` adds stability/alpha
//! and stability/size, whose trajectories are short on purpose.

use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

const PRODUCTION_MD: [&str; 5] = [
    "results/models/summary.json",
    "results/paper-fig1/summary.json",
    "results/md-coverage/summary.json",
    "results/auto-sweep/summary.json",
    "results/flow-pictures/summary.json",
];
const SHORT_MD: [&str; 2] = [
    "results/stability/alpha/summary.json",
    "results/stability/size/summary.json",
];

/// Whitespace collapsed to single spaces, so that a quote may span the docs' line breaks.
fn normalize(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Committed files, read once.
#[derive(Default)]
struct Files {
    json: HashMap<String, Value>,
    tables: HashMap<String, (Vec<String>, Vec<Vec<String>>)>,
}

impl Files {
    fn json(&mut self, file: &str) -> Result<&Value, String> {
        if !self.json.contains_key(file) {
            let text = std::fs::read_to_string(root().join(file))
                .map_err(|e| format!("cannot read {file}: {e}"))?;
            let v: Value =
                serde_json::from_str(&text).map_err(|e| format!("{file} is not JSON: {e}"))?;
            self.json.insert(file.to_string(), v);
        }
        Ok(&self.json[file])
    }

    fn table(&mut self, file: &str) -> Result<&(Vec<String>, Vec<Vec<String>>), String> {
        if !self.tables.contains_key(file) {
            let text = std::fs::read_to_string(root().join(file))
                .map_err(|e| format!("cannot read {file}: {e}"))?;
            let sep = if file.ends_with(".csv") { ',' } else { '\t' };
            let mut lines = text.lines().filter(|l| !l.trim().is_empty());
            let header: Vec<String> = lines
                .next()
                .ok_or(format!("{file} is empty"))?
                .split(sep)
                .map(str::to_string)
                .collect();
            let rows = lines
                .map(|l| l.split(sep).map(str::to_string).collect())
                .collect();
            self.tables.insert(file.to_string(), (header, rows));
        }
        Ok(&self.tables[file])
    }

    /// The numbers a reference names in `file`.
    fn resolve(&mut self, file: &str, reference: &str) -> Result<Vec<f64>, String> {
        if file.ends_with(".json") {
            let v = self.json(file)?;
            json_path(v, reference).map_err(|e| format!("{file}#{reference}: {e}"))
        } else if file.ends_with(".tsv") || file.ends_with(".csv") {
            let (header, rows) = self.table(file)?;
            table_cell(header, rows, reference)
                .map(|x| vec![x])
                .map_err(|e| format!("{file}#{reference}: {e}"))
        } else {
            Err(format!("{file}: not a JSON, TSV or CSV file"))
        }
    }
}

fn matches(value: &Value, want: &str) -> bool {
    match (value, want.parse::<f64>()) {
        (Value::Number(n), Ok(w)) => n
            .as_f64()
            .is_some_and(|x| (x - w).abs() <= 1e-9 * w.abs().max(1.0)),
        (Value::String(s), _) => s == want,
        (Value::Bool(b), _) => b.to_string() == want,
        _ => false,
    }
}

fn selector_keeps(element: &Value, selector: &str) -> bool {
    selector.split('&').all(|cond| {
        let Some((k, w)) = cond.split_once('=') else {
            return false;
        };
        element.get(k).is_some_and(|v| matches(v, w))
    })
}

/// `a.b[3].c[*].d[model=md&alpha=0.7].e`: the numbers at that path.
fn json_path(root: &Value, path: &str) -> Result<Vec<f64>, String> {
    let mut current: Vec<&Value> = vec![root];
    // Split at the dots outside brackets: a selector may hold a decimal (`alpha=0.7`).
    let mut segments = Vec::new();
    let (mut depth, mut start) = (0usize, 0usize);
    for (i, c) in path.char_indices() {
        match c {
            '[' => depth += 1,
            ']' => depth = depth.saturating_sub(1),
            '.' if depth == 0 => {
                segments.push(&path[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    segments.push(&path[start..]);
    for segment in segments {
        let (name, mut rest) = match segment.find('[') {
            Some(i) => (&segment[..i], &segment[i..]),
            None => (segment, ""),
        };
        if !name.is_empty() {
            current = current
                .into_iter()
                .map(|v| v.get(name).ok_or(format!("no key `{name}`")))
                .collect::<Result<_, _>>()?;
        }
        while let Some(stripped) = rest.strip_prefix('[') {
            let end = stripped
                .find(']')
                .ok_or(format!("unclosed `[` in `{segment}`"))?;
            let selector = &stripped[..end];
            rest = &stripped[end + 1..];
            let mut next = Vec::new();
            for v in current {
                let items = v.as_array().ok_or(format!("`{segment}` is not a list"))?;
                if selector == "*" {
                    next.extend(items.iter());
                } else if let Some((a, b)) = selector
                    .split_once(':')
                    .and_then(|(a, b)| Some((a.parse::<usize>().ok()?, b.parse::<usize>().ok()?)))
                {
                    next.extend(
                        items
                            .get(a..b)
                            .ok_or(format!("no elements {a}:{b} in `{segment}`"))?,
                    );
                } else if let Ok(i) = selector.parse::<usize>() {
                    next.push(
                        items
                            .get(i)
                            .ok_or(format!("no element {i} in `{segment}`"))?,
                    );
                } else {
                    next.extend(items.iter().filter(|e| selector_keeps(e, selector)));
                }
            }
            if next.is_empty() {
                return Err(format!("`{segment}` selects nothing"));
            }
            current = next;
        }
    }
    current
        .into_iter()
        .map(|v| v.as_f64().ok_or(format!("`{path}` is not a number: {v}")))
        .collect()
}

fn table_cell(header: &[String], rows: &[Vec<String>], reference: &str) -> Result<f64, String> {
    let (row, column) = reference
        .rsplit_once('/')
        .ok_or("a table field is ROW/COLUMN")?;
    let col = header
        .iter()
        .position(|h| h == column)
        .ok_or(format!("no column `{column}`"))?;
    let picked: Vec<&Vec<String>> = if let Ok(i) = row.parse::<usize>() {
        rows.get(i).into_iter().collect()
    } else {
        rows.iter()
            .filter(|r| {
                row.split('&').all(|cond| {
                    cond.split_once('=').is_some_and(|(k, w)| {
                        header.iter().position(|h| h == k).is_some_and(|j| {
                            r.get(j).is_some_and(|cell| {
                                cell == w
                                    || matches!((cell.parse::<f64>(), w.parse::<f64>()), (Ok(a), Ok(b)) if (a - b).abs() < 1e-9)
                            })
                        })
                    })
                })
            })
            .collect()
    };
    match picked.as_slice() {
        [one] => one
            .get(col)
            .ok_or(format!("row has no column `{column}`"))?
            .trim()
            .parse::<f64>()
            .map_err(|e| format!("`{column}` is not a number: {e}")),
        [] => Err(format!("no row `{row}`")),
        _ => Err(format!("row `{row}` matches {} rows", picked.len())),
    }
}

/// The inverse-variance pool of the MD runs of the paper's sheared gas at α.
fn md_pool(files: &mut Files, alpha: f64, k: f64, with_short: bool) -> Result<f64, String> {
    let mut sources: Vec<&str> = PRODUCTION_MD.to_vec();
    if with_short {
        sources.extend(SHORT_MD);
    }
    let key = if k < 2.0 { "N_eps2" } else { "decay_rate" };
    let (mut w, mut wx, mut n) = (0.0, 0.0, 0.0);
    for file in sources {
        let summary = files.json(file)?;
        for scene in summary["scenes"]
            .as_array()
            .ok_or(format!("{file}: no scenes"))?
        {
            let is =
                |k: &str, want: f64| scene[k].as_f64().is_some_and(|x| (x - want).abs() < 1e-9);
            let same_gas = scene["model"] == "md"
                && is("dim", 2.0)
                && is("particles", 2000.0)
                && is("density", 0.02)
                && is("shear_rate", 6.32e-3)
                && is("alpha", alpha);
            let (Some(v), Some(e)) = (scene[key]["value"].as_f64(), scene[key]["error"].as_f64())
            else {
                continue;
            };
            if same_gas && e > 0.0 {
                w += 1.0 / (e * e);
                wx += v / (e * e);
                n += 1.0;
            }
        }
    }
    if n == 0.0 {
        return Err(format!("no MD run of the paper's gas at α = {alpha}"));
    }
    Ok(match k as i64 {
        0 | 2 => wx / w,
        1 | 3 => 1.0 / w.sqrt(),
        4 => n,
        _ => return Err(format!("mdpool's k is 0–4, not {k}")),
    })
}

/// A recursive-descent evaluator of the `=EXPR` fields.
struct Parser<'a> {
    s: &'a [u8],
    i: usize,
    source: &'a str,
    files: &'a mut Files,
}

type V = Vec<f64>;

fn broadcast(a: &V, b: &V, f: impl Fn(f64, f64) -> f64) -> Result<V, String> {
    map_n(&[a.clone(), b.clone()], |x| f(x[0], x[1]))
}

/// `f` over the arguments element by element, a one-number argument standing for every element.
fn map_n(args: &[V], f: impl Fn(&[f64]) -> f64) -> Result<V, String> {
    let n = args.iter().map(Vec::len).max().unwrap_or(0);
    if let Some(bad) = args.iter().find(|a| a.len() != 1 && a.len() != n) {
        return Err(format!("lists of {} and {n} numbers", bad.len()));
    }
    Ok((0..n)
        .map(|i| {
            let x: Vec<f64> = args
                .iter()
                .map(|a| if a.len() == 1 { a[0] } else { a[i] })
                .collect();
            f(&x)
        })
        .collect())
}

impl Parser<'_> {
    fn skip(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip();
        self.s.get(self.i).copied()
    }

    fn expect(&mut self, c: u8) -> Result<(), String> {
        if self.peek() == Some(c) {
            self.i += 1;
            Ok(())
        } else {
            Err(format!("expected `{}` at {}", c as char, self.i))
        }
    }

    fn expr(&mut self) -> Result<V, String> {
        let mut acc = self.term()?;
        while let Some(c @ (b'+' | b'-')) = self.peek() {
            self.i += 1;
            let rhs = self.term()?;
            acc = broadcast(&acc, &rhs, |x, y| if c == b'+' { x + y } else { x - y })?;
        }
        Ok(acc)
    }

    fn term(&mut self) -> Result<V, String> {
        let mut acc = self.factor()?;
        while let Some(c @ (b'*' | b'/')) = self.peek() {
            self.i += 1;
            let rhs = self.factor()?;
            acc = broadcast(&acc, &rhs, |x, y| if c == b'*' { x * y } else { x / y })?;
        }
        Ok(acc)
    }

    fn factor(&mut self) -> Result<V, String> {
        match self.peek() {
            Some(b'-') => {
                self.i += 1;
                Ok(self.factor()?.into_iter().map(|x| -x).collect())
            }
            Some(b'(') => {
                self.i += 1;
                let v = self.expr()?;
                self.expect(b')')?;
                Ok(v)
            }
            Some(b'{') => {
                let start = self.i + 1;
                let end = start
                    + self.s[start..]
                        .iter()
                        .position(|&c| c == b'}')
                        .ok_or("unclosed `{`")?;
                self.i = end + 1;
                let reference = std::str::from_utf8(&self.s[start..end]).unwrap();
                let (file, path) = reference
                    .split_once('#')
                    .unwrap_or((self.source, reference));
                let file = file.to_string();
                self.files.resolve(&file, path)
            }
            Some(c) if c.is_ascii_digit() || c == b'.' => {
                let start = self.i;
                while self.i < self.s.len()
                    && (self.s[self.i].is_ascii_digit()
                        || self.s[self.i] == b'.'
                        || self.s[self.i] == b'e'
                        || (matches!(self.s[self.i], b'+' | b'-') && self.s[self.i - 1] == b'e'))
                {
                    self.i += 1;
                }
                let text = std::str::from_utf8(&self.s[start..self.i]).unwrap();
                Ok(vec![text.parse().map_err(|e| format!("`{text}`: {e}"))?])
            }
            Some(c) if c.is_ascii_alphabetic() => {
                let start = self.i;
                while self.i < self.s.len()
                    && (self.s[self.i].is_ascii_alphanumeric() || self.s[self.i] == b'_')
                {
                    self.i += 1;
                }
                let name = std::str::from_utf8(&self.s[start..self.i])
                    .unwrap()
                    .to_string();
                self.expect(b'(')?;
                let mut args = vec![self.expr()?];
                while self.peek() == Some(b',') {
                    self.i += 1;
                    args.push(self.expr()?);
                }
                self.expect(b')')?;
                self.call(&name, args)
            }
            other => Err(format!(
                "unexpected {:?} at {}",
                other.map(|c| c as char),
                self.i
            )),
        }
    }

    fn call(&mut self, name: &str, args: Vec<V>) -> Result<V, String> {
        let arity = |n: usize| {
            if args.len() == n {
                Ok(())
            } else {
                Err(format!("{name} takes {n} arguments, got {}", args.len()))
            }
        };
        let scalar = |v: &V| {
            if v.len() == 1 {
                Ok(v[0])
            } else {
                Err(format!("{name} wants a number, got a list of {}", v.len()))
            }
        };
        let all: Vec<f64> = args.iter().flatten().copied().collect();
        match name {
            "sqrt" => {
                arity(1)?;
                map_n(&args, |x| x[0].sqrt())
            }
            "abs" => {
                arity(1)?;
                map_n(&args, |x| x[0].abs())
            }
            "rel" => {
                arity(2)?;
                map_n(&args, |x| 100.0 * (x[0] / x[1] - 1.0))
            }
            "sig" => {
                arity(4)?;
                map_n(&args, |x| (x[0] - x[2]) / x[1].hypot(x[3]))
            }
            "relerr" => {
                arity(4)?;
                map_n(&args, |x| 100.0 * x[1].hypot(x[0] / x[2] * x[3]) / x[2])
            }
            "to2" => {
                arity(3)?;
                map_n(&args, |x| x[0] * (x[2] / (0.02 * x[1])).powi(2))
            }
            "min" => Ok(vec![all.iter().copied().fold(f64::INFINITY, f64::min)]),
            "max" => Ok(vec![all.iter().copied().fold(f64::NEG_INFINITY, f64::max)]),
            "mean" => Ok(vec![all.iter().sum::<f64>() / all.len() as f64]),
            "sum" => Ok(vec![all.iter().sum::<f64>()]),
            "sumsq" => Ok(vec![all.iter().map(|x| x * x).sum::<f64>()]),
            "rms" => Ok(vec![
                (all.iter().map(|x| x * x).sum::<f64>() / all.len() as f64).sqrt(),
            ]),
            "count" => Ok(vec![all.len() as f64]),
            "mdpool" | "mdpool_all" => {
                arity(2)?;
                let (alpha, k) = (scalar(&args[0])?, scalar(&args[1])?);
                Ok(vec![md_pool(self.files, alpha, k, name == "mdpool_all")?])
            }
            _ => Err(format!("unknown function `{name}`")),
        }
    }
}

fn evaluate(files: &mut Files, source: &str, field: &str) -> Result<f64, String> {
    let values = if let Some(expr) = field.strip_prefix('=') {
        let mut p = Parser {
            s: expr.as_bytes(),
            i: 0,
            source,
            files,
        };
        let v = p.expr()?;
        if p.peek().is_some() {
            return Err(format!("trailing text at {} of `{expr}`", p.i));
        }
        v
    } else {
        files.resolve(source, field)?
    };
    match values.as_slice() {
        [x] if x.is_finite() => Ok(*x),
        [x] => Err(format!("not finite: {x}")),
        v => Err(format!("a list of {} numbers, not one", v.len())),
    }
}

/// The stated value, as the quote writes it: the text's minus signs are U+2212, and a
/// claim of "4.3% below" may drop the sign the table keeps.
fn value_in_quote(quote: &str, value: &str) -> bool {
    let q = quote.replace('\u{2212}', "-");
    let bare = value.trim_start_matches(['-', '+']);
    q.contains(value) || q.contains(bare)
}

struct Claim {
    line: usize,
    doc: String,
    quote: String,
    source: String,
    field: String,
    value: String,
    tolerance: String,
}

fn claims(path: &Path) -> Vec<Claim> {
    let text = std::fs::read_to_string(path).expect("docs/claims.tsv");
    let mut rows = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let (_, header) = rows.next().expect("claims.tsv has a header");
    assert_eq!(
        header.split('\t').collect::<Vec<_>>(),
        ["doc", "quote", "source", "field", "value", "tolerance"],
        "claims.tsv header"
    );
    rows.map(|(i, l)| {
        let c: Vec<&str> = l.split('\t').collect();
        assert_eq!(
            c.len(),
            6,
            "claims.tsv line {}: {} columns, not 6",
            i + 1,
            c.len()
        );
        Claim {
            line: i + 1,
            doc: c[0].into(),
            quote: c[1].into(),
            source: c[2].into(),
            field: c[3].into(),
            value: c[4].into(),
            tolerance: c[5].into(),
        }
    })
    .collect()
}

fn check(
    claim: &Claim,
    docs: &mut HashMap<String, String>,
    files: &mut Files,
) -> Result<(), String> {
    if !docs.contains_key(&claim.doc) {
        let text = std::fs::read_to_string(root().join(&claim.doc))
            .map_err(|e| format!("cannot read {}: {e}", claim.doc))?;
        docs.insert(claim.doc.clone(), normalize(&text));
    }
    let quote = normalize(&claim.quote);
    if !docs[&claim.doc].contains(&quote) {
        return Err(format!("the text is not in {}: «{quote}»", claim.doc));
    }
    if !value_in_quote(&quote, &claim.value) {
        return Err(format!(
            "the stated value {} is not in the quoted text «{quote}»",
            claim.value
        ));
    }
    let stated: f64 = claim
        .value
        .parse()
        .map_err(|e| format!("value `{}`: {e}", claim.value))?;
    let tol: f64 = claim
        .tolerance
        .parse()
        .map_err(|e| format!("tolerance `{}`: {e}", claim.tolerance))?;
    if tol.is_nan() || tol <= 0.0 {
        return Err(format!("tolerance {tol} is not positive"));
    }
    let actual = evaluate(files, &claim.source, &claim.field)?;
    if (actual - stated).abs() > tol {
        return Err(format!(
            "{} says {stated}, {} gives {actual:.6} (tolerance {tol})",
            claim.doc, claim.source
        ));
    }
    Ok(())
}

#[test]
fn every_claim_of_the_docs_matches_its_file() {
    let table = root().join("docs/claims.tsv");
    let list = claims(&table);
    let mut docs = HashMap::new();
    let mut files = Files::default();
    let mut failures = Vec::new();
    for claim in &list {
        if let Err(e) = check(claim, &mut docs, &mut files) {
            failures.push(format!("docs/claims.tsv line {}: {e}", claim.line));
        }
    }
    let per_doc = list.iter().fold(HashMap::<&str, usize>::new(), |mut m, c| {
        *m.entry(c.doc.as_str()).or_default() += 1;
        m
    });
    let mut per_doc: Vec<_> = per_doc.into_iter().collect();
    per_doc.sort();
    println!("{} claims checked: {per_doc:?}", list.len());
    assert!(list.len() >= 40, "only {} claims", list.len());
    assert!(
        failures.is_empty(),
        "{} of {} claims fail:\n{}",
        failures.len(),
        list.len(),
        failures.join("\n")
    );
}

#[test]
fn the_evaluator_reads_what_it_is_given() {
    let v: Value = serde_json::from_str(
        r#"{"scenes":[{"model":"md","alpha":0.7,"x":{"value":2.0}},{"model":"dsmc","alpha":0.7,"x":{"value":3.0}}]}"#,
    )
    .unwrap();
    assert_eq!(json_path(&v, "scenes[1].x.value").unwrap(), vec![3.0]);
    assert_eq!(json_path(&v, "scenes[*].x.value").unwrap(), vec![2.0, 3.0]);
    assert_eq!(
        json_path(&v, "scenes[model=dsmc&alpha=0.7].x.value").unwrap(),
        vec![3.0]
    );
    assert!(json_path(&v, "scenes[model=langevin].x.value").is_err());
    assert!(json_path(&v, "scenes[0].y").is_err());
    let mut files = Files::default();
    files.json.insert("t.json".into(), v);
    let eval = |f: &mut Files, e: &str| evaluate(f, "t.json", e);
    assert_eq!(
        eval(&mut files, "=rel({scenes[1].x.value}, {scenes[0].x.value})").unwrap(),
        50.0
    );
    assert_eq!(
        eval(&mut files, "=max({scenes[*].x.value}) - 2 * (1 + -0.5)").unwrap(),
        2.0
    );
    assert_eq!(eval(&mut files, "=sig(3, 0.3, 2, 0.4)").unwrap(), 2.0);
    let re = eval(&mut files, "=relerr(3, 0.3, 2, 0.4)").unwrap();
    assert!(
        (re - 100.0 * (0.09f64 + 2.25 * 0.16).sqrt() / 2.0).abs() < 1e-12,
        "{re}"
    );
    assert_eq!(eval(&mut files, "=to2(100, 1, 0.04)").unwrap(), 400.0);
    assert!((eval(&mut files, "=rms(3, 4, 0, 0, 0)").unwrap() - 5.0f64.sqrt()).abs() < 1e-12);
    assert_eq!(
        eval(&mut files, "=sumsq({scenes[0:2].x.value})").unwrap(),
        13.0
    );
    assert_eq!(
        eval(&mut files, "=count({scenes[1:2].x.value})").unwrap(),
        1.0
    );
    assert!(
        eval(&mut files, "={scenes[*].x.value}").is_err(),
        "a list is not one value"
    );
    assert!(eval(&mut files, "=nope(1)").is_err());
    let header: Vec<String> = ["a", "b"].iter().map(|s| s.to_string()).collect();
    let rows = vec![
        vec!["x".to_string(), "1.5".to_string()],
        vec!["y".to_string(), "2".to_string()],
    ];
    assert_eq!(table_cell(&header, &rows, "a=y/b").unwrap(), 2.0);
    assert_eq!(table_cell(&header, &rows, "0/b").unwrap(), 1.5);
    assert!(table_cell(&header, &rows, "a=z/b").is_err());
    assert!(value_in_quote("−4.6% ± 0.7% (6.2σ)", "-4.6"));
    assert!(value_in_quote("−4.6% ± 0.7% (6.2σ)", "-6.2"));
    assert!(!value_in_quote("−4.6% ± 0.7% (6.2σ)", "-4.7"));
}
