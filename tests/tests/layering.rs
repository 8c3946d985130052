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

/// The workspace's build scripts: the root package's and each crate's `build.rs`.
fn build_scripts() -> Vec<PathBuf> {
    CRATES.iter().map(|&(_, dir)| root().join(dir).join("build.rs")).filter(|p| p.is_file()).collect()
}

#[test]
fn no_build_script_scans_a_folder_or_reads_rust_sources() {
    let scripts = build_scripts();
    assert!(!scripts.is_empty(), "proto/build.rs generates the gRPC code and the config sections");
    for script in scripts {
        let code = code(&script);
        // Listing a folder, or naming the crate's sources (its `src/`).
        for banned in ["read_dir", "walkdir", "glob(", "\"src", "/src/"] {
            assert!(!code.contains(banned), "{}: names {banned:?}; modules are declared with `mod`, not discovered", script.display());
        }
    }
}

/// A function's first line: `fn name`, after visibility and qualifiers.
fn function_name(line: &str) -> Option<&str> {
    let mut rest = line.trim_start();
    for prefix in ["pub(crate) ", "pub(super) ", "pub ", "const ", "async ", "unsafe ", "extern \"C\" "] {
        rest = rest.strip_prefix(prefix).unwrap_or(rest);
    }
    let name = rest.strip_prefix("fn ")?;
    Some(name.split(|c: char| !(c.is_alphanumeric() || c == '_')).next().unwrap_or_default())
}

/// Every function with a body in `text` that is longer than `limit` lines, as
/// `(line, name, lines)`: the body ends at the first line that closes it at the indent
/// of its `fn` (the sources are rustfmt-formatted). A file's inline test module is left out.
fn long_functions(text: &str, limit: usize) -> Vec<(usize, String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let end = lines.windows(2).position(|w| w[0].starts_with("#[cfg(test)]") && w[1].contains("mod tests")).unwrap_or(lines.len());
    let lines = &lines[..end];
    let mut long = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let Some(name) = function_name(line) else { continue };
        let indent = &line[..line.len() - line.trim_start().len()];
        // The signature runs to its body's `{`, or ends with `;` (a declaration).
        let Some(open) = (i..lines.len()).find(|&j| lines[j].contains('{') || lines[j].trim_end().ends_with(';')) else { continue };
        if !lines[open].contains('{') || (open == i && lines[i].trim_end().ends_with('}')) {
            continue;
        }
        let close = (open + 1..lines.len()).find(|&k| lines[k].trim_end() == format!("{indent}}}")).unwrap_or(lines.len() - 1);
        let length = close - i + 1;
        if length > limit {
            long.push((i + 1, name.to_string(), length));
        }
    }
    long
}

#[test]
fn no_function_outside_tests_is_over_120_lines() {
    let mut long = Vec::new();
    for &(_, dir) in CRATES {
        let files = sources(&root().join(dir).join("src"))
            .into_iter()
            .chain(build_scripts().into_iter().filter(|p| p.starts_with(root().join(dir))));
        for file in files.filter(|f| f.file_name().is_some_and(|n| n != "tests.rs")) {
            for (line, name, length) in long_functions(&std::fs::read_to_string(&file).unwrap(), 120) {
                long.push(format!("{}:{line} {name} ({length} lines)", file.display()));
            }
        }
    }
    assert!(long.is_empty(), "functions over 120 lines; split them into named phases: {long:#?}");
}

#[test]
fn the_length_checker_measures_a_function_to_its_closing_brace() {
    let body = "    let x = 1;\n".repeat(5);
    let text = format!(
        "pub fn short() {{\n{body}}}\n\nimpl A {{\n    pub(crate) fn inner(\n        a: u32,\n    ) -> u32 {{\n{body}    }}\n    fn declared(&self);\n}}\n"
    );
    assert_eq!(long_functions(&text, 6), [(1, "short".to_string(), 7), (10, "inner".to_string(), 9)]);
    assert!(long_functions(&text, 10).is_empty());
    let tests = format!("#[cfg(test)]\nmod tests {{\n    fn long() {{\n{}    }}\n}}\n", body.repeat(40));
    assert!(long_functions(&tests, 10).is_empty(), "a test module is left out");
}

/// Each learner module's folder or file (`learner/src/algo/<name>`) and the algos it serves,
/// read from its `pub const ALGOS: &[Algo] = &[Algo::X, …];`.
fn algo_modules() -> Vec<(PathBuf, Vec<String>)> {
    let dir = root().join("learner/src/algo");
    let mut modules = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap().flatten() {
        let path = entry.path();
        let main = if path.is_dir() { path.join("mod.rs") } else { path.clone() };
        if main.file_name().is_some_and(|n| n == "mod.rs") && !path.is_dir() {
            continue;
        }
        let code = code(&main);
        let Some(list) = code.split("pub const ALGOS: &[Algo] =").nth(1) else { continue };
        let list = list.split(';').next().unwrap_or_default();
        let algos = list.split("Algo::").skip(1).map(|v| v.split(|c: char| !c.is_alphanumeric()).next().unwrap().to_string()).collect();
        modules.push((path.with_extension(""), algos));
    }
    modules
}

/// The registry's algo variants: `Algo::X` of the `names!` enum `Algo`.
fn registry_algos() -> Vec<String> {
    let code = code(&root().join("proto/src/registry.rs"));
    let body = code.split("pub enum Algo(\"algo\") {").nth(1).unwrap().split('}').next().unwrap();
    body.lines().filter_map(|l| l.trim().split(" = ").next().filter(|v| !v.is_empty()).map(str::to_string)).collect()
}

#[test]
fn an_algo_is_named_in_code_only_by_its_own_modules_and_the_registry() {
    let algos = registry_algos();
    assert!(algos.len() >= 12 && algos.contains(&"Hippo".to_string()), "{algos:?}");
    let modules = algo_modules();
    let mut strays = Vec::new();
    for &(_, dir) in CRATES {
        for file in sources(&root().join(dir).join("src")) {
            let relative = file.strip_prefix(root()).unwrap_or(&file);
            let in_tests = relative.components().any(|c| c.as_os_str() == "tests" || c.as_os_str() == "tests.rs");
            if in_tests || relative.ends_with("proto/src/registry.rs") {
                continue;
            }
            for path in paths(&code(&file)) {
                let Some(i) = path.iter().position(|s| s == "Algo") else { continue };
                let Some(variant) = path.get(i + 1).filter(|v| algos.contains(v)) else { continue };
                let own = modules.iter().any(|(module, served)| served.contains(variant) && file.with_extension("").starts_with(module));
                if !own {
                    strays.push(format!("{}: Algo::{variant}", relative.display()));
                }
            }
        }
    }
    strays.sort();
    strays.dedup();
    assert!(strays.is_empty(), "an algo named outside its own learner module and the registry (ask its registry row instead): {strays:#?}");
}
