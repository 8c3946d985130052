//! The documentation stands alone and reads as a guide: README.md and ARCHITECTURE.md
//! within their lengths, no commit hash, issue number or date in their prose or docs/'s,
//! no reference to a document outside the repository, and every file of docs/results
//! reachable from its index.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// README.md, ARCHITECTURE.md, docs/*.md and docs/results/README.md (the run records'
/// tables under docs/results are measurements, not prose).
fn prose() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md"), root().join("ARCHITECTURE.md"), root().join("docs/results/README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
}

/// Words of `text` that look like a commit hash: 7 to 40 hex digits with a letter among
/// them (so 2048000 is a number) and a digit (so "deadbeef"-like words are rare English).
fn hash_like(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| (7..=40).contains(&w.len()) && w.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)))
        .filter(|w| w.bytes().any(|b| b.is_ascii_alphabetic()) && w.bytes().any(|b| b.is_ascii_digit()))
        .map(str::to_string)
        .collect()
}

#[test]
fn hash_like_finds_hashes_not_numbers() {
    assert_eq!(hash_like("fixed in 4a2fc09, at 2048000 steps (9211f27)"), ["4a2fc09", "9211f27"]);
    assert!(hash_like("a 0xdeadbeef-free 1234567 line").is_empty());
}

#[test]
fn readme_and_architecture_keep_to_their_lengths() {
    for (file, most) in [("README.md", 300), ("ARCHITECTURE.md", 400)] {
        let lines = read(&root().join(file)).lines().count();
        assert!(lines <= most, "{file} has {lines} lines, at most {most}: move detail into docs/");
    }
}

#[test]
fn the_docs_name_no_commit_issue_number_or_date_and_no_document_outside_the_repository() {
    let outside = ["ALGORITHMS.md", "TASKS.md", "BENCHMARKS.md", "STYLE.md", "API-NOTES.md", "shared/design", "../papers", "../shared"];
    let mut found = Vec::new();
    for file in prose() {
        let text = read(&file);
        let name = file.strip_prefix(root()).unwrap_or(&file).display().to_string();
        for (n, line) in text.lines().enumerate() {
            let at = format!("{name}:{}", n + 1);
            found.extend(hash_like(line).into_iter().map(|h| format!("{at}: commit-like {h:?}")));
            let lower = line.to_lowercase();
            if let Some(i) = lower.find("issue ")
                && lower[i + 6..].starts_with(|c: char| c.is_ascii_digit())
            {
                found.push(format!("{at}: an issue number"));
            }
            if line.contains("2026-") || line.contains("2025-") {
                found.push(format!("{at}: a date"));
            }
            found.extend(outside.iter().filter(|o| line.contains(*o)).map(|o| format!("{at}: names {o}, outside the repository")));
        }
    }
    assert!(found.is_empty(), "{}", found.join("\n"));
}

/// The targets of a markdown text's links `](target)` that are paths inside the repository.
fn links(text: &str) -> Vec<String> {
    text.split("](")
        .skip(1)
        .filter_map(|rest| rest.split(')').next())
        .filter(|target| !target.contains("://") && !target.starts_with('#'))
        .map(|target| target.split('#').next().unwrap_or(target).to_string())
        .collect()
}

/// Every file under `dir`, but for the contents of run records (folders with a bench.json)
/// and dotfiles (`.gitignore`).
fn files_outside_run_records(dir: &Path, out: &mut Vec<PathBuf>) {
    if dir.join("bench.json").is_file() {
        return;
    }
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        if path.is_dir() { files_outside_run_records(&path, out) } else { out.push(path) }
    }
}

#[test]
fn every_file_of_the_results_folder_is_reachable_from_its_index() {
    let results = root().join("docs/results");
    // Follow links from the index through every linked markdown file of the folder.
    let mut reached = std::collections::BTreeSet::new();
    let mut queue = vec![results.join("README.md")];
    let mut broken = Vec::new();
    while let Some(page) = queue.pop() {
        if !reached.insert(page.clone()) {
            continue;
        }
        let folder = page.parent().unwrap().to_path_buf();
        for target in links(&read(&page)) {
            let path = folder.join(&target);
            let Ok(path) = path.canonicalize() else {
                broken.push(format!("{} links to {target}, which does not exist", page.display()));
                continue;
            };
            if path.starts_with(results.canonicalize().unwrap()) && path.extension().is_some_and(|e| e == "md") {
                queue.push(path);
            } else {
                reached.insert(path);
            }
        }
    }
    let reached: std::collections::BTreeSet<PathBuf> = reached.iter().filter_map(|p| p.canonicalize().ok()).collect();
    let mut files = Vec::new();
    files_outside_run_records(&results, &mut files);
    let missing: Vec<String> = files
        .iter()
        .filter(|f| !reached.contains(&f.canonicalize().unwrap()))
        .map(|f| f.strip_prefix(&results).unwrap().display().to_string())
        .collect();
    assert!(broken.is_empty(), "{}", broken.join("\n"));
    assert!(missing.is_empty(), "not reachable by links from docs/results/README.md: {missing:?}");
}

#[test]
fn link_targets_are_read_from_markdown() {
    let text = "see [a](x/a.md) and [b](b.png#top), not [c](https://example.org/c) or [d](#here)";
    assert_eq!(links(text), ["x/a.md", "b.png"]);
}

#[test]
fn every_link_of_the_docs_resolves_inside_the_repository() {
    let mut broken = Vec::new();
    for page in prose() {
        for target in links(&read(&page)) {
            if !page.parent().unwrap().join(&target).exists() {
                broken.push(format!("{}: {target}", page.strip_prefix(root()).unwrap_or(&page).display()));
            }
        }
    }
    assert!(broken.is_empty(), "links to nothing: {broken:?}");
}

/// Every run folder under `dir` (one with a config.toml), recursively.
fn run_records(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.join("config.toml").is_file() {
            out.push(path);
        } else if path.is_dir() {
            run_records(&path, out);
        }
    }
}

#[test]
fn every_committed_run_record_loads_and_is_what_its_spec_resolves_to_today() {
    use praxis_proto::config::RunConfig;
    let mut records = Vec::new();
    run_records(&root().join("docs/results"), &mut records);
    assert!(records.len() >= 100, "the benchmarks' run records: {}", records.len());
    for dir in records {
        let config = RunConfig::load(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        // Its complete sections as a spec again: what the algo reads, accepted as overrides.
        let spec = praxis_coordinator::spec::to_spec(&config);
        let unread = config.unread_overrides(&spec);
        assert!(unread.is_empty(), "{}: {unread:?}", dir.display());
        let mut errors = Vec::new();
        let spec = praxis_proto::grpc::RunSpec { run_dir: String::new(), ..spec };
        let mut again = praxis_coordinator::spec::settings(&spec, Path::new("runs"), &mut errors);
        assert!(errors.is_empty(), "{}: {errors:?}", dir.display());
        again.run_dir.clone_from(&config.run_dir);
        again.skills.clone_from(&config.skills);
        again.instance.clone_from(&config.instance);
        assert_eq!(again.as_read(), config.as_read(), "{}: resolves to another run today", dir.display());
    }
}
