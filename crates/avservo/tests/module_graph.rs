//! The crate's module graph has no cycle, and crate-internal code names items by module path
//! (`crate::arm::Arm`), never through the root re-exports (`crate::Config`).
//!
//! Read from the sources: every `crate::<module>` outside comments is an edge from the file's
//! top-level module to <module>. `lib.rs` (declarations and re-exports) and `#[deprecated]` items
//! (aliases of former names, up to the next blank line) are not dependencies.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// (module -> modules it names, root re-exports named from inside the crate)
fn graph() -> (BTreeMap<String, BTreeSet<String>>, Vec<String>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let modules: BTreeSet<String> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod ").map(|m| m.trim_end_matches([';', ' ', '{']).to_string()))
        .collect();
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    let (mut g, mut via_root) = (BTreeMap::<String, BTreeSet<String>>::new(), Vec::new());
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        if rel == Path::new("lib.rs") {
            continue;
        }
        let first = rel.components().next().unwrap().as_os_str().to_string_lossy().to_string();
        let from = first.trim_end_matches(".rs").to_string();
        let edges = g.entry(from.clone()).or_default();
        let mut skipping = false;
        for (n, line) in std::fs::read_to_string(&f).unwrap().lines().enumerate() {
            let l = line.trim();
            if l.starts_with("#[deprecated") {
                skipping = true;
            }
            if skipping {
                skipping = !l.is_empty();
                continue;
            }
            let code = match l.find("//") {
                Some(i) => &l[..i],
                None => l,
            };
            for (i, _) in code.match_indices("crate::") {
                let name: String = code[i + 7..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                if modules.contains(&name) {
                    if name != from {
                        edges.insert(name);
                    }
                } else {
                    via_root.push(format!("{}:{}: crate::{name}", rel.display(), n + 1));
                }
            }
        }
    }
    (g, via_root)
}

/// A cycle through `m`, if any (depth-first search).
fn cycle_from(g: &BTreeMap<String, BTreeSet<String>>, m: &str, path: &mut Vec<String>, done: &mut BTreeSet<String>) -> Option<Vec<String>> {
    if let Some(i) = path.iter().position(|p| p == m) {
        let mut c = path[i..].to_vec();
        c.push(m.to_string());
        return Some(c);
    }
    if done.contains(m) {
        return None;
    }
    path.push(m.to_string());
    for n in g.get(m).into_iter().flatten() {
        if let Some(c) = cycle_from(g, n, path, done) {
            return Some(c);
        }
    }
    path.pop();
    done.insert(m.to_string());
    None
}

#[test]
fn no_module_imports_itself_through_others() {
    let (g, _) = graph();
    assert!(g.len() > 20, "module graph not read ({} modules)", g.len());
    let mut done = BTreeSet::new();
    for m in g.keys() {
        if let Some(c) = cycle_from(&g, m, &mut Vec::new(), &mut done) {
            panic!("import cycle in the crate: {}", c.join(" -> "));
        }
    }
}

#[test]
fn crate_internal_code_imports_by_module_path() {
    let (_, via_root) = graph();
    assert!(via_root.is_empty(), "names through the root re-exports (use crate::<module>::<name>):\n{}", via_root.join("\n"));
}
