//! The layering the sources keep, read from the sources themselves: the crate graph
//! (the learner never depends on the actor), no import circle between sibling modules of
//! any crate, and no source file over 800 lines outside `tests/`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The workspace root.
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The folder of each workspace crate, the root package's `src/` included.
const CRATES: &[(&str, &str)] = &[
    ("praxis", "."),
    ("praxis-proto", "proto"),
    ("praxis-policy", "policy"),
    ("praxis-actor", "actor"),
    ("praxis-learner", "learner"),
    ("praxis-coordinator", "coordinator"),
];

/// The praxis crates a crate's manifest names under `[dependencies]` (not dev or build).
fn normal_dependencies(dir: &str) -> BTreeSet<String> {
    let text = std::fs::read_to_string(root().join(dir).join("Cargo.toml")).unwrap();
    let mut in_deps = false;
    let mut deps = BTreeSet::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
        } else if in_deps && let Some(name) = line.split(['.', ' ', '=']).next().filter(|n| n.starts_with("praxis-")) {
            deps.insert(name.to_string());
        }
    }
    deps
}

#[test]
fn the_learner_and_the_actor_meet_only_in_the_policy_and_proto_crates() {
    let deps: BTreeMap<&str, BTreeSet<String>> = CRATES.iter().map(|&(name, dir)| (name, normal_dependencies(dir))).collect();
    let closure = |start: &str| {
        let mut seen = BTreeSet::new();
        let mut stack = vec![start.to_string()];
        while let Some(crate_name) = stack.pop() {
            for dep in &deps[crate_name.as_str()] {
                if seen.insert(dep.clone()) {
                    stack.push(dep.clone());
                }
            }
        }
        seen
    };
    let learner = closure("praxis-learner");
    assert!(!learner.contains("praxis-actor"), "praxis-learner depends on the actor: {learner:?}");
    assert_eq!(learner, BTreeSet::from(["praxis-policy".to_string(), "praxis-proto".to_string()]));
    let actor = closure("praxis-actor");
    assert!(!actor.contains("praxis-learner"), "praxis-actor depends on the learner: {actor:?}");
    assert_eq!(deps["praxis-proto"], BTreeSet::new(), "proto is the bottom of the graph");
    assert!(!closure("praxis-coordinator").iter().any(|d| d == "praxis-actor" || d == "praxis-learner"));
}

/// Every `.rs` file under `dir`, recursively.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// A file's module path within its crate (`src/a/b.rs` and `src/a/b/mod.rs` are `a::b`),
/// `None` for a test module file.
fn module_of(src: &Path, file: &Path) -> Option<Vec<String>> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut path: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if matches!(path.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        path.pop();
    }
    (path.last().map(String::as_str) != Some("tests")).then_some(path)
}

/// The code of a file without comments and without its inline test module.
fn code(file: &Path) -> String {
    let text = std::fs::read_to_string(file).unwrap();
    let text = text.split("#[cfg(test)]\nmod tests {").next().unwrap_or_default();
    let text = text.split("#[cfg(test)]\npub(crate) mod tests {").next().unwrap_or_default();
    text.lines().map(|l| l.split("//").next().unwrap_or_default()).collect::<Vec<_>>().join("\n")
}

/// The paths `word::word::…` a piece of code names, with the word before the first `::`.
fn paths(code: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let chars: Vec<char> = code.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let word = |c: char| c.is_alphanumeric() || c == '_';
        if word(chars[i]) && (i == 0 || !(word(chars[i - 1]) || chars[i - 1] == ':')) {
            let mut segments = Vec::new();
            let mut j = i;
            loop {
                let start = j;
                while j < chars.len() && word(chars[j]) {
                    j += 1;
                }
                segments.push(chars[start..j].iter().collect::<String>());
                if j + 2 < chars.len() && chars[j] == ':' && chars[j + 1] == ':' && word(chars[j + 2]) {
                    j += 2;
                } else {
                    break;
                }
            }
            if segments.len() > 1 {
                out.push(segments);
            }
            i = j.max(i + 1);
        } else {
            i += 1;
        }
    }
    out
}

/// The module a path from module `from` reaches, if it names one of `modules`.
fn target(modules: &BTreeSet<Vec<String>>, from: &[String], path: &[String]) -> Option<Vec<String>> {
    let mut base: Vec<String> = match path[0].as_str() {
        "crate" => Vec::new(),
        "self" => from.to_vec(),
        "super" => from[..from.len().saturating_sub(1)].to_vec(),
        _ => from.to_vec(),
    };
    let mut rest = if matches!(path[0].as_str(), "crate" | "self" | "super") { &path[1..] } else { path };
    while rest.first().is_some_and(|s| s == "super") {
        base.pop();
        rest = &rest[1..];
    }
    // The longest prefix that is a module (a bare first word must be a child module).
    let full: Vec<String> = base.iter().cloned().chain(rest.iter().cloned()).collect();
    (base.len() + usize::from(!matches!(path[0].as_str(), "crate" | "self" | "super"))..=full.len())
        .rev()
        .map(|k| full[..k].to_vec())
        .find(|m| modules.contains(m))
}

/// The import circles between sibling modules of the crate in `dir`: each `use` or path
/// from one module to another is an edge between the children of their common ancestor
/// that hold them (a module and its own ancestors count as one).
fn circles(dir: &str) -> Vec<Vec<String>> {
    let src = root().join(dir).join("src");
    let files: Vec<(Vec<String>, PathBuf)> = sources(&src).into_iter().filter_map(|f| module_of(&src, &f).map(|m| (m, f))).collect();
    let modules: BTreeSet<Vec<String>> = files.iter().map(|(m, _)| m.clone()).collect();
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (module, file) in &files {
        for path in paths(&code(file)) {
            let Some(to) = target(&modules, module, &path) else { continue };
            let common = module.iter().zip(&to).take_while(|(a, b)| a == b).count();
            if common == module.len() || common == to.len() {
                continue;
            }
            edges.entry(module[..=common].to_vec()).or_default().insert(to[..=common].to_vec());
        }
    }
    // Cycles: every node from which it can come back to itself, grouped.
    let reach = |from: &Vec<String>| {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.clone()];
        while let Some(node) = stack.pop() {
            for next in edges.get(&node).into_iter().flatten() {
                if seen.insert(next.clone()) {
                    stack.push(next.clone());
                }
            }
        }
        seen
    };
    let mut found: Vec<Vec<String>> = Vec::new();
    for node in edges.keys() {
        let back = reach(node);
        if back.contains(node) {
            let mut circle: Vec<String> = back
                .iter()
                .filter(|other| reach(other).contains(node))
                .map(|m| if m.is_empty() { "crate".into() } else { m.join("::") })
                .collect();
            circle.sort();
            if !found.contains(&circle) {
                found.push(circle);
            }
        }
    }
    found
}

#[test]
fn no_crate_has_an_import_circle_between_sibling_modules() {
    let all: Vec<(String, Vec<Vec<String>>)> =
        CRATES.iter().map(|&(name, dir)| (name.to_string(), circles(dir))).filter(|(_, c)| !c.is_empty()).collect();
    assert!(all.is_empty(), "import circles: {all:?}");
}

#[test]
fn the_checker_finds_a_circle_and_names_its_modules() {
    let dir = std::env::temp_dir().join(format!("praxis-layering-{}", std::process::id()));
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("a")).unwrap();
    std::fs::write(src.join("lib.rs"), "mod a;\nmod b;\n").unwrap();
    std::fs::write(src.join("a/mod.rs"), "mod inner;\nuse inner::X;\n").unwrap();
    std::fs::write(src.join("a/inner.rs"), "use crate::b::Y; // a comment naming crate::c\n").unwrap();
    std::fs::write(src.join("b.rs"), "use super::a::Z;\n").unwrap();
    let found = circles(dir.to_str().unwrap());
    assert_eq!(found, [vec!["a".to_string(), "b".to_string()]]);
    std::fs::write(src.join("b.rs"), "pub struct Y;\n").unwrap();
    assert!(circles(dir.to_str().unwrap()).is_empty(), "a parent using its child is no circle");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn no_source_file_outside_tests_is_over_800_lines() {
    let mut long = Vec::new();
    for &(_, dir) in CRATES {
        for file in sources(&root().join(dir).join("src")) {
            let lines = std::fs::read_to_string(&file).unwrap().lines().count();
            if lines > 800 {
                long.push(format!("{} ({lines})", file.display()));
            }
        }
    }
    assert!(long.is_empty(), "files over 800 lines: {long:?}");
}
