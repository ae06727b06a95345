//! The module graph of every crate of the workspace: which top-level module uses which (`use
//! crate::…` and `crate::…` paths in code, `super::…` from a top-level module's own file; doc
//! comments and `#[cfg(test)]` modules left out). It must have no cycle, so that every module can
//! be read knowing only the ones below it.
//!
//! `cargo test --test module_graph -- --nocapture` prints the graph that ARCHITECTURE.md shows.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Top-level module → the top-level modules its code names.
type Graph = BTreeMap<String, BTreeSet<String>>;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).expect("read a source folder").map(|e| e.expect("entry").path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file belongs to (`None` for the crate root), and whether the file is
/// that module's own file (where `super::` names the crate root).
fn top_module(src: &Path, file: &Path) -> (Option<String>, bool) {
    let rel = file.strip_prefix(src).expect("file under src");
    let parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    match parts.as_slice() {
        [one] if one == "lib.rs" || one == "main.rs" => (None, false),
        [one] => (Some(one.trim_end_matches(".rs").to_string()), true),
        [first, rest @ ..] => (Some(first.clone()), rest.len() == 1 && rest[0] == "mod.rs"),
        [] => (None, false),
    }
}

/// The identifiers that follow `prefix` in `line`.
fn names_after<'a>(line: &'a str, prefix: &str) -> Vec<&'a str> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().next_back();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let end = rest.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(rest.len());
        if end > 0 {
            out.push(&rest[..end]);
        }
    }
    out
}

/// Every name a `crate::{a, b::c}` group lists first.
fn grouped_names(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("crate::{") {
        rest = &rest[i + "crate::{".len()..];
        let mut depth = 1;
        let mut item = String::new();
        for c in rest.chars() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                _ => {}
            }
            if depth == 0 || (depth == 1 && c == ',') {
                out.push(item.trim().split("::").next().unwrap_or("").to_string());
                item.clear();
                if depth == 0 {
                    break;
                }
            } else if depth == 1 {
                item.push(c);
            } else if c != '{' {
                // Inside a nested group: only the first segment matters.
            }
        }
    }
    out.retain(|n| !n.is_empty());
    out
}

fn graph_of(src: &Path) -> Graph {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut modules = BTreeSet::new();
    for f in &files {
        if let (Some(m), _) = top_module(src, f) {
            modules.insert(m);
        }
    }
    let mut graph: Graph = modules.iter().map(|m| (m.clone(), BTreeSet::new())).collect();
    for f in &files {
        let (Some(from), own_file) = top_module(src, f) else { continue };
        // A module's tests in their own file (`#[cfg(test)] mod tests;`) test, they are not used.
        if f.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(f).expect("read a source file");
        // The code of the file before its test module, comments left out, as one text: a
        // `use crate::{…}` group may span lines.
        let mut code = String::new();
        for line in text.lines() {
            let t = line.trim_start();
            if t.starts_with("#[cfg(test)]") {
                break;
            }
            if !t.starts_with("//") {
                code.push_str(line);
                code.push('\n');
            }
        }
        let mut named: Vec<String> = names_after(&code, "crate::").into_iter().map(str::to_string).collect();
        named.extend(grouped_names(&code));
        if own_file {
            named.extend(names_after(&code, "super::").into_iter().map(str::to_string));
        }
        for to in named {
            if to != from && modules.contains(&to) {
                graph.get_mut(&from).expect("module").insert(to);
            }
        }
    }
    graph
}

/// One cycle of `graph`, if any, as the modules around it.
fn find_cycle(graph: &Graph) -> Option<Vec<String>> {
    fn visit(n: &str, graph: &Graph, state: &mut BTreeMap<String, u8>, stack: &mut Vec<String>) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in &graph[n] {
            match state.get(m).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == m).unwrap_or(0);
                    let mut cycle = stack[at..].to_vec();
                    cycle.push(m.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(m, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if state.get(n).copied().unwrap_or(0) == 0
            && let Some(c) = visit(n, graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_crate_has_an_import_cycle_between_its_modules() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut failures = Vec::new();
    for (name, src) in [
        ("posegauge-shared", root.join("shared/src")),
        ("posegauge-publisher", root.join("publisher/src")),
        ("posegauge-evaluator", root.join("evaluator/src")),
        ("posegauge", root.join("src")),
    ] {
        let graph = graph_of(&src);
        println!("{name}:");
        for (from, to) in &graph {
            let to: Vec<&str> = to.iter().map(String::as_str).collect();
            println!("  {from} -> {}", if to.is_empty() { "(nothing)".to_string() } else { to.join(", ") });
        }
        if let Some(cycle) = find_cycle(&graph) {
            failures.push(format!("{name}: {}", cycle.join(" -> ")));
        }
    }
    assert!(failures.is_empty(), "import cycles:\n{}", failures.join("\n"));
}

#[test]
fn the_scanner_sees_cycles_and_grouped_imports() {
    let dir = std::env::temp_dir().join(format!("posegauge-modgraph-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("b")).expect("dir");
    std::fs::write(dir.join("lib.rs"), "pub mod a;\npub mod b;\npub mod c;\n").expect("lib");
    std::fs::write(dir.join("a.rs"), "use crate::{\n    c::X,\n    b::{Y, Z},\n};\n").expect("a");
    std::fs::write(dir.join("b/mod.rs"), "pub fn f() { super::c::g() }\n/// [`crate::a`]\n").expect("b");
    std::fs::write(
        dir.join("c.rs"),
        "// crate::a in a comment\npub fn g() {}\n#[cfg(test)]\nmod t { use crate::a; }\n",
    )
    .expect("c");
    let graph = graph_of(&dir);
    assert_eq!(graph["a"], ["b", "c"].iter().map(|s| s.to_string()).collect());
    assert_eq!(graph["b"], ["c"].iter().map(|s| s.to_string()).collect());
    assert!(graph["c"].is_empty(), "comments and test modules do not count: {:?}", graph["c"]);
    assert_eq!(find_cycle(&graph), None);
    std::fs::write(dir.join("c.rs"), "use crate::a::X;\n").expect("c");
    let cycle = find_cycle(&graph_of(&dir)).expect("a cycle");
    assert_eq!(cycle.first(), cycle.last());
    let _ = std::fs::remove_dir_all(&dir);
}
