//! The house's shape (issue 24 item 4): no file-level import circle inside a crate.
//!
//! Every crate of the workspace is read as text from its roots (`src/lib.rs`, `src/main.rs`,
//! `src/bin/*.rs`, `tests/*.rs`, `tests/*/main.rs`), its file modules found through their
//! `mod name;` declarations, and every path that starts with `crate::`, `super::` or `self::` —
//! in a `use` tree or written inline in the code (`crate::load::table_files(dir)`) — resolved to
//! the file of the module it names (the longest prefix of the path that is a file module).
//! Comments, strings and `$crate::` in macros do not count; an inline `mod tests { use
//! super::*; }` names its own file, which is not an edge; references from a `#[cfg(test)]`
//! module (inline or a file) are not edges either: a file's tests may reach anywhere in the
//! crate without making the file depend on it. A file that imports from another file
//! that imports (perhaps through others) from the first is a circle, and the test names it with
//! the line of every edge.
//!
//! Not counted (as in the issue's count of circles): bare relative paths such as `pub use
//! write::write_report;` in a parent re-exporting a child, and `mod` declarations themselves.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A token of Rust source, with comments, strings and character literals removed.
#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    Sep,
    Punct(char),
}

/// Tokenises `src` into (token, line) pairs, dropping comments, string/char literals and
/// lifetimes' quotes: only the shape the import parser needs.
fn tokens(src: &str) -> Vec<(Tok, usize)> {
    let c: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let mut line = 1;
    let mut i = 0;
    // Skips a string body starting after its opening quote; `hashes` for raw strings.
    let skip_str = |mut i: usize, raw: bool, hashes: usize, line: &mut usize| -> usize {
        while i < c.len() {
            match c[i] {
                '\n' => *line += 1,
                '\\' if !raw => i += 1,
                '"' if c[i + 1..]
                    .iter()
                    .take(hashes)
                    .filter(|&&h| h == '#')
                    .count()
                    == hashes =>
                {
                    return i + 1 + hashes;
                }
                _ => {}
            }
            i += 1;
        }
        i
    };
    while i < c.len() {
        let ch = c[i];
        let next = c.get(i + 1).copied().unwrap_or('\0');
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && next == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && next == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if c[i] == '\n' {
                        line += 1;
                    }
                    i += 1;
                }
            }
        } else if ch == '"' {
            i = skip_str(i + 1, false, 0, &mut line);
        } else if (ch == 'r' || ch == 'b') && (next == '"' || next == '#' || next == 'r') && {
            // r"…", r#"…"#, b"…", br"…", br#"…"#
            let mut j = i + 1;
            if ch == 'b' && c.get(j) == Some(&'r') {
                j += 1;
            }
            let raw = ch == 'r' || j > i + 1;
            let mut h = 0;
            while raw && c.get(j + h) == Some(&'#') {
                h += 1;
            }
            c.get(j + h) == Some(&'"') && (raw || h == 0)
        } {
            let mut j = i + 1;
            if ch == 'b' && c.get(j) == Some(&'r') {
                j += 1;
            }
            let raw = ch == 'r' || j > i + 1;
            let mut h = 0;
            while raw && c.get(j + h) == Some(&'#') {
                h += 1;
            }
            i = skip_str(j + h + 1, raw, h, &mut line);
        } else if ch == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
            if next == '\\' {
                i += 2;
                while i < c.len() && c[i] != '\'' {
                    i += 1;
                }
                i += 1;
            } else if c.get(i + 2) == Some(&'\'') {
                i += 3;
            } else {
                i += 1;
            }
        } else if ch.is_alphanumeric() || ch == '_' {
            let s = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            out.push((Tok::Ident(c[s..i].iter().collect()), line));
        } else if ch == ':' && next == ':' {
            out.push((Tok::Sep, line));
            i += 2;
        } else {
            out.push((Tok::Punct(ch), line));
            i += 1;
        }
    }
    out
}

/// The paths of one `use` tree (the tokens between `use` and `;`), each as its segments;
/// `{self, …}` stands for the prefix itself, `*` and `as` aliases end a path.
fn use_paths(toks: &[Tok]) -> Vec<Vec<String>> {
    fn tree(toks: &[Tok], i: &mut usize, prefix: &[String], out: &mut Vec<Vec<String>>) {
        let mut path = prefix.to_vec();
        loop {
            match toks.get(*i) {
                Some(Tok::Ident(s)) if s == "as" => {
                    *i += 2; // and the alias
                    break;
                }
                // `{self, …}`: the prefix itself.
                Some(Tok::Ident(s)) if s == "self" && !prefix.is_empty() && path == prefix => {
                    *i += 1;
                }
                Some(Tok::Ident(s)) => {
                    path.push(s.clone());
                    *i += 1;
                }
                Some(Tok::Sep) => *i += 1,
                Some(Tok::Punct('*')) => {
                    *i += 1;
                    break;
                }
                Some(Tok::Punct('{')) => {
                    *i += 1;
                    while !matches!(toks.get(*i), None | Some(Tok::Punct('}'))) {
                        let before = *i;
                        tree(toks, i, &path, out);
                        if toks.get(*i) == Some(&Tok::Punct(',')) || *i == before {
                            *i += 1;
                        }
                    }
                    *i += 1; // the `}`
                    return;
                }
                _ => break,
            }
        }
        out.push(path);
    }
    let mut out = Vec::new();
    tree(toks, &mut 0, &[], &mut out);
    out
}

/// One reference from a file: the path (segments, starting with `crate`, `super` or `self`)
/// at a line, seen from the module `at` (the file's module path plus any inline modules).
struct Reference {
    at: Vec<String>,
    path: Vec<String>,
    line: usize,
}

/// The file's `mod name;` declarations (with whether each is `#[cfg(test)]`) and its
/// `crate::` / `super::` / `self::` references outside `#[cfg(test)]` modules: a file's tests
/// may reach anywhere in the crate without making the file depend on it.
fn scan(src: &str, module: &[String]) -> (Vec<(String, bool)>, Vec<Reference>) {
    let toks = tokens(src);
    let t: Vec<Tok> = toks.iter().map(|(t, _)| t.clone()).collect();
    let ident = |k: usize| match t.get(k) {
        Some(Tok::Ident(s)) => Some(s.as_str()),
        _ => None,
    };
    let mut children = Vec::new();
    let mut refs = Vec::new();
    let mut depth = 0usize;
    // Inline modules open: (name, brace depth inside it, under `#[cfg(test)]`).
    let mut inline: Vec<(String, usize, bool)> = Vec::new();
    let at = |inline: &[(String, usize, bool)]| {
        let mut m = module.to_vec();
        m.extend(inline.iter().map(|(n, _, _)| n.clone()));
        m
    };
    // Whether the item whose keyword is at `k` carries `#[cfg(test)]`: the attributes between
    // the previous item's end and the keyword.
    let cfg_test = |k: usize| {
        let from = (0..k)
            .rev()
            .find(|&p| matches!(t[p], Tok::Punct(';' | '{' | '}')))
            .map_or(0, |p| p + 1);
        t[from..k].windows(4).any(|w| {
            w == [
                Tok::Ident("cfg".into()),
                Tok::Punct('('),
                Tok::Ident("test".into()),
                Tok::Punct(')'),
            ]
        })
    };
    let mut k = 0;
    while k < t.len() {
        let in_test = inline.iter().any(|(_, _, test)| *test);
        match &t[k] {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => {
                if inline.last().is_some_and(|(_, d, _)| *d == depth) {
                    inline.pop();
                }
                depth = depth.saturating_sub(1);
            }
            Tok::Ident(s) if s == "mod" => {
                if let Some(name) = ident(k + 1) {
                    match t.get(k + 2) {
                        Some(Tok::Punct(';')) if inline.is_empty() => {
                            children.push((name.into(), cfg_test(k)));
                        }
                        Some(Tok::Punct('{')) => {
                            inline.push((name.into(), depth + 1, cfg_test(k)));
                        }
                        _ => {}
                    }
                }
            }
            Tok::Ident(s) if s == "use" => {
                let end = (k + 1..t.len())
                    .find(|&e| t[e] == Tok::Punct(';'))
                    .unwrap_or(t.len());
                for path in use_paths(&t[k + 1..end]) {
                    if !in_test
                        && path
                            .first()
                            .is_some_and(|s| s == "crate" || s == "super" || s == "self")
                    {
                        refs.push(Reference {
                            at: at(&inline),
                            path,
                            line: toks[k].1,
                        });
                    }
                }
                k = end;
                continue;
            }
            Tok::Ident(s)
                if (s == "crate" || s == "super" || s == "self")
                    && t.get(k + 1) == Some(&Tok::Sep)
                    && !matches!(
                        k.checked_sub(1).map(|p| &t[p]),
                        Some(Tok::Sep | Tok::Punct('$'))
                    ) =>
            {
                let mut path = vec![s.clone()];
                let mut e = k + 1;
                while t.get(e) == Some(&Tok::Sep) {
                    match ident(e + 1) {
                        Some(seg) => path.push(seg.into()),
                        None => break,
                    }
                    e += 2;
                }
                if !in_test {
                    refs.push(Reference {
                        at: at(&inline),
                        path,
                        line: toks[k].1,
                    });
                }
                k = e;
                continue;
            }
            _ => {}
        }
        k += 1;
    }
    (children, refs)
}

/// One crate's file modules: module path → (file, whether it is test-only).
fn modules(root: &Path) -> BTreeMap<Vec<String>, (PathBuf, bool)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![(Vec::<String>::new(), root.to_path_buf(), true, false)];
    while let Some((module, file, owns_dir, test)) = stack.pop() {
        let Ok(src) = std::fs::read_to_string(&file) else {
            continue;
        };
        let dir = file.parent().unwrap().to_path_buf();
        let child_dir = if owns_dir {
            dir
        } else {
            dir.join(file.file_stem().unwrap())
        };
        for (name, child_test) in scan(&src, &module).0 {
            let mut m = module.clone();
            m.push(name.clone());
            let flat = child_dir.join(format!("{name}.rs"));
            let test = test || child_test;
            if flat.is_file() {
                stack.push((m, flat, false, test));
            } else {
                stack.push((m, child_dir.join(&name).join("mod.rs"), true, test));
            }
        }
        out.insert(module, (file, test));
    }
    out
}

/// An edge: from file → to file, with the line and the path that makes it.
type Edges = BTreeMap<PathBuf, BTreeMap<PathBuf, (usize, String)>>;

/// The file-level import graph of the crate rooted at `root`.
fn graph(root: &Path) -> Edges {
    let mods = modules(root);
    let mut edges: Edges = BTreeMap::new();
    for (module, (file, test)) in &mods {
        edges.entry(file.clone()).or_default();
        if *test {
            continue;
        }
        let src = std::fs::read_to_string(file).unwrap();
        for r in scan(&src, module).1 {
            let mut base: Vec<String> = match r.path[0].as_str() {
                "crate" => Vec::new(),
                _ => r.at.clone(),
            };
            let mut rest = &r.path[1..];
            if r.path[0] == "super" {
                base.pop();
                while rest.first().is_some_and(|s| s == "super") {
                    base.pop();
                    rest = &rest[1..];
                }
            }
            let mut full = base;
            full.extend(rest.iter().cloned());
            let (target, _) = (0..=full.len())
                .rev()
                .find_map(|n| mods.get(&full[..n]))
                .unwrap();
            if target != file {
                edges
                    .entry(file.clone())
                    .or_default()
                    .entry(target.clone())
                    .or_insert((r.line, r.path.join("::")));
            }
        }
    }
    edges
}

/// Every circle of the graph, one per strongly connected set of files, as the files in order
/// (the first repeated at the end is implied).
fn circles(edges: &Edges) -> Vec<Vec<PathBuf>> {
    // Tarjan's strongly connected components.
    struct T<'a> {
        edges: &'a Edges,
        index: BTreeMap<&'a PathBuf, usize>,
        low: BTreeMap<&'a PathBuf, usize>,
        on: BTreeSet<&'a PathBuf>,
        stack: Vec<&'a PathBuf>,
        sccs: Vec<Vec<&'a PathBuf>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a PathBuf) {
        let i = t.index.len();
        t.index.insert(v, i);
        t.low.insert(v, i);
        t.stack.push(v);
        t.on.insert(v);
        for w in t.edges[v].keys() {
            if !t.index.contains_key(w) {
                visit(t, w);
                let lw = t.low[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(w) {
                let iw = t.index[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut scc = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                scc.push(w);
                if w == v {
                    break;
                }
            }
            t.sccs.push(scc);
        }
    }
    let mut t = T {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        on: BTreeSet::new(),
        stack: Vec::new(),
        sccs: Vec::new(),
    };
    for v in edges.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    let mut out = Vec::new();
    for scc in t.sccs.iter().filter(|s| s.len() > 1) {
        // The shortest circle through the set's first file, by breadth-first search inside it.
        let set: BTreeSet<&PathBuf> = scc.iter().copied().collect();
        let start = *set.iter().next().unwrap();
        let mut prev: BTreeMap<&PathBuf, &PathBuf> = BTreeMap::new();
        let mut queue = std::collections::VecDeque::from([start]);
        'bfs: while let Some(v) = queue.pop_front() {
            for w in edges[v].keys().filter(|w| set.contains(w)) {
                if w == start {
                    prev.insert(start, v);
                    break 'bfs;
                }
                if !prev.contains_key(w) {
                    prev.insert(w, v);
                    queue.push_back(w);
                }
            }
        }
        let mut cycle = vec![start.clone()];
        let mut v = prev[start];
        while v != start {
            cycle.push(v.clone());
            v = prev[v];
        }
        cycle[1..].reverse();
        out.push(cycle);
    }
    out
}

/// `a.rs → b.rs (b.rs at a.rs:12: crate::b::f) → a.rs (…)`, relative to `base`.
fn describe(cycle: &[PathBuf], edges: &Edges, base: &Path) -> String {
    let rel = |p: &Path| p.strip_prefix(base).unwrap_or(p).display().to_string();
    let mut s = rel(&cycle[0]);
    for (i, from) in cycle.iter().enumerate() {
        let to = &cycle[(i + 1) % cycle.len()];
        let (line, path) = &edges[from][to];
        s.push_str(&format!(" → {} ({}:{line}: {path})", rel(to), rel(from)));
    }
    s
}

/// The crate roots of every package under `workspace`.
fn crate_roots(workspace: &Path) -> Vec<PathBuf> {
    let mut roots = Vec::new();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(workspace)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("Cargo.toml").is_file() && p.join("src").is_dir())
        .collect();
    dirs.sort();
    let rs_in = |d: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .collect();
        v.sort();
        v
    };
    for d in dirs {
        for f in ["src/lib.rs", "src/main.rs"] {
            if d.join(f).is_file() {
                roots.push(d.join(f));
            }
        }
        for p in rs_in(&d.join("src/bin"))
            .into_iter()
            .chain(rs_in(&d.join("tests")))
        {
            if p.extension().is_some_and(|e| e == "rs") {
                roots.push(p);
            } else if p.join("main.rs").is_file() {
                roots.push(p.join("main.rs"));
            }
        }
    }
    roots
}

#[test]
fn no_file_level_import_circle_in_any_crate() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let roots = crate_roots(workspace);
    // The workspace's library crates must all be found, or the test reads nothing.
    for lib in ["engine", "experiments", "analysis", "tests", "bench"] {
        assert!(
            roots.contains(&workspace.join(lib).join("src/lib.rs")),
            "{lib}/src/lib.rs not found among the crate roots"
        );
    }
    let mut found = Vec::new();
    let mut files = 0;
    let mut edges_seen = 0;
    for root in &roots {
        let edges = graph(root);
        files += edges.len();
        edges_seen += edges.values().map(BTreeMap::len).sum::<usize>();
        for c in circles(&edges) {
            found.push(describe(&c, &edges, workspace));
        }
    }
    // The reading must have seen the house: well over a hundred files and their imports.
    assert!(
        files > 100 && edges_seen > 200,
        "{files} files, {edges_seen} edges"
    );
    assert!(
        found.is_empty(),
        "file-level import circles (break each with a small module below both sides):\n{}",
        found.join("\n")
    );
}

fn scratch_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("formation-house-{name}-{}", std::process::id()))
}

/// A small crate written to a temporary directory, to show the reader finds a circle and does
/// not invent one.
fn scratch_crate(name: &str, files: &[(&str, &str)]) -> PathBuf {
    let dir = scratch_dir(name);
    let _ = std::fs::remove_dir_all(&dir);
    for (path, text) in files {
        let p = dir.join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    dir
}

#[test]
fn a_circle_is_found_and_named_and_none_is_invented() {
    let dir = scratch_crate(
        "circle",
        &[
            (
                "src/lib.rs",
                "pub mod a;\npub mod b;\npub mod sweep;\n/// x\npub struct E;\n",
            ),
            // a → b through a `use` group; b → a only inline, in a function body.
            (
                "src/a.rs",
                "use crate::{E, b::{self, G}};\npub fn f() -> G { b::g() }\n",
            ),
            (
                "src/b.rs",
                "// crate::sweep::x is a comment, not an edge\npub struct G;\n\
                 pub fn g() -> G { let _ = \"crate::sweep::y\"; crate::a::f(); G }\n",
            ),
            // dir/mod.rs with children reached through super::; one of them, c, reaches d
            // and d reaches back to c through super::super::.
            (
                "src/sweep/mod.rs",
                "pub mod c;\npub mod d;\npub use c::C;\n",
            ),
            (
                "src/sweep/c.rs",
                "use super::d::D;\npub struct C(D);\n#[cfg(test)]\nmod tests {\n    use super::*;\n    \
                 fn t() -> C { todo!() }\n}\n",
            ),
            (
                "src/sweep/d.rs",
                "pub struct D;\nfn h() { let _: Option<super::super::sweep::c::C> = None; }\n",
            ),
        ],
    );
    let edges = graph(&dir.join("src/lib.rs"));
    let mut found: Vec<String> = circles(&edges)
        .iter()
        .map(|c| describe(c, &edges, &dir))
        .collect();
    found.sort();
    assert_eq!(
        found,
        [
            "src/a.rs → src/b.rs (src/a.rs:1: crate::b) → src/a.rs (src/b.rs:3: crate::a::f)",
            "src/sweep/c.rs → src/sweep/d.rs (src/sweep/c.rs:1: super::d::D) → src/sweep/c.rs \
             (src/sweep/d.rs:2: super::super::sweep::c::C)",
        ],
        "{edges:#?}"
    );
    // Nothing from the comment or the string, and the tests module's `super::*` names c.rs.
    let b = &edges[&dir.join("src/b.rs")];
    assert_eq!(b.keys().collect::<Vec<_>>(), [&dir.join("src/a.rs")]);
    assert!(!edges[&dir.join("src/sweep/c.rs")].contains_key(&dir.join("src/sweep/c.rs")));

    // Untied through a module below both, as in the house: no circle.
    let dir = scratch_crate(
        "untied",
        &[
            ("src/lib.rs", "pub mod a;\npub mod b;\npub mod shared;\n"),
            ("src/shared.rs", "pub struct G;\n"),
            (
                "src/a.rs",
                "use crate::shared::G;\npub fn f() -> G { crate::b::g() }\n",
            ),
            // The tests of b may use a: not an edge of b.rs.
            (
                "src/b.rs",
                "use crate::shared::G;\npub fn g() -> G { G }\n#[cfg(test)]\n#[allow(unused)]\n\
                 mod tests {\n    use crate::a::f;\n    #[test]\n    fn t() { crate::a::f(); }\n}\n",
            ),
        ],
    );
    let edges = graph(&dir.join("src/lib.rs"));
    assert!(circles(&edges).is_empty(), "{edges:#?}");
    assert_eq!(edges[&dir.join("src/a.rs")].len(), 2);
    assert_eq!(edges[&dir.join("src/b.rs")].len(), 1);
    for name in ["circle", "untied"] {
        let _ = std::fs::remove_dir_all(scratch_dir(name));
    }
}
