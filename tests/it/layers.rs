//! The layers import in one direction only (issue 11): core ← scenario ←
//! recording ← app ← `main`, with no cycle between modules, and Rerun is
//! used by the recording layer alone. Checked on the source text of the
//! library's non-test code (unit-test modules, `tests.rs` files and the
//! test-only `testkit` may use any layer, as a dev-dependency would).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layer of each top-level module: 0 core, 1 scenario, 2 recording, 3 app.
const LAYERS: &[(&str, u8)] = &[
    ("grid", 0),
    ("rng", 0),
    ("vehicle", 0),
    ("sensor", 0),
    ("map", 0),
    ("levelset", 0),
    ("planner", 0),
    ("sim", 0),
    ("config", 1),
    ("generate", 1),
    ("batch", 1),
    ("budget", 1),
    ("geo", 1),
    ("npy", 1),
    ("input", 1),
    ("output", 1),
    ("paths", 2),
    ("viz", 2),
    ("rrd", 2),
    ("app", 3),
];

fn layer(module: &str) -> Option<u8> {
    LAYERS.iter().find(|l| l.0 == module).map(|l| l.1)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The file's non-test code: comment lines dropped, and everything from
/// a `#[cfg(test)]` module on (test modules close their files here).
fn production_code(text: &str) -> String {
    let mut out = String::new();
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]") {
            match lines.peek().map(|l| l.trim()) {
                Some(next) if next.ends_with(';') => {
                    lines.next();
                    continue;
                }
                _ => break,
            }
        }
        if !t.starts_with("//") {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// Module name → the modules its non-test code names as `crate::X`.
fn imports() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut deps: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let parts: Vec<_> = rel
            .iter()
            .map(|p| p.to_string_lossy().into_owned())
            .collect();
        let module = parts[0].trim_end_matches(".rs").to_owned();
        let is_test_file = parts.iter().any(|p| p == "tests" || p == "tests.rs");
        if matches!(module.as_str(), "main" | "lib" | "testkit") || is_test_file {
            continue;
        }
        let code = production_code(&std::fs::read_to_string(&f).unwrap());
        let entry = deps.entry(module.clone()).or_default();
        for (i, _) in code.match_indices("crate::") {
            let name: String = code[i + 7..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if name != module {
                entry.insert(name);
            }
        }
        for needle in ["rerun::", "re_log_encoding"] {
            if code.contains(needle) && !matches!(module.as_str(), "viz" | "rrd") {
                entry.insert(format!("<{needle}>"));
            }
        }
    }
    deps
}

#[test]
fn no_module_imports_from_a_layer_above_it() {
    let deps = imports();
    let mut wrong = Vec::new();
    for (m, ds) in &deps {
        let lm = layer(m).unwrap_or_else(|| panic!("module {m} has no layer in LAYERS"));
        for d in ds {
            if d.starts_with('<') {
                wrong.push(format!("{m} uses {d}: only viz and rrd talk to Rerun"));
                continue;
            }
            let ld = layer(d).unwrap_or_else(|| panic!("{m} imports {d}, which has no layer"));
            if ld > lm {
                wrong.push(format!("{m} (layer {lm}) imports {d} (layer {ld})"));
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
    // The check sees the imports it should (it is not vacuous).
    assert!(deps["sim"].contains("planner") && deps["app"].contains("viz"));
}

#[test]
fn modules_import_each_other_in_one_direction_only() {
    let deps = imports();
    // Depth-first search for a cycle.
    fn visit<'a>(
        m: &'a str,
        deps: &'a BTreeMap<String, BTreeSet<String>>,
        stack: &mut Vec<&'a str>,
        done: &mut BTreeSet<&'a str>,
    ) -> Option<Vec<String>> {
        if let Some(i) = stack.iter().position(|s| *s == m) {
            let mut cycle: Vec<String> = stack[i..].iter().map(|s| s.to_string()).collect();
            cycle.push(m.to_owned());
            return Some(cycle);
        }
        if !done.insert(m) {
            return None;
        }
        stack.push(m);
        for d in deps.get(m).into_iter().flatten() {
            if !d.starts_with('<') {
                if let Some(c) = visit(d, deps, stack, done) {
                    return Some(c);
                }
            }
        }
        stack.pop();
        None
    }
    let mut done = BTreeSet::new();
    for m in deps.keys() {
        if let Some(cycle) = visit(m, &deps, &mut Vec::new(), &mut done) {
            panic!("import cycle: {}", cycle.join(" → "));
        }
    }
}
