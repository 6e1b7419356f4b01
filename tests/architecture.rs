//! The layout keeps its shape: no library file over 700 lines, and no cycle in the file-level
//! module graph of any crate (an edge from file A to file B when A names B through `crate::`,
//! `super::` or `self::`, an item a module re-exports from a child counting as the child): the
//! files of each crate form layers, each using only the ones below it. `TBN_ARCH_EDGES=src cargo test --test architecture --
//! --nocapture` prints a folder's edges.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Module = Vec<String>;

/// Every `.rs` file under `root` as its module path (`mod.rs`, `lib.rs`, `main.rs` name their
/// folder), with its path.
fn modules(root: &Path) -> BTreeMap<Module, PathBuf> {
    let mut found = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let relative = path.strip_prefix(root).unwrap().with_extension("");
                let mut module: Module = relative
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                if matches!(
                    module.last().map(String::as_str),
                    Some("mod" | "lib" | "main")
                ) {
                    module.pop();
                }
                found.insert(module, path);
            }
        }
    }
    found
}

/// The source without comments and without a trailing inline `mod tests { .. }`.
fn code_of(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = match text.find("#[cfg(test)]\nmod tests {") {
        Some(i) => &text[..i],
        None => &text,
    };
    text.lines()
        .map(|line| match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn identifier(text: &str) -> (&str, &str) {
    let end = text
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(text.len());
    (&text[..end], &text[end..])
}

/// Per module, the names it re-exports from a child file (`pub use child::{A, B}` or
/// `pub(crate) use child::A`), so that `crate::A` counts as naming the child.
fn reexports(files: &BTreeMap<Module, PathBuf>) -> BTreeMap<(Module, String), Module> {
    let mut map = BTreeMap::new();
    for (module, path) in files {
        let code = code_of(path);
        for statement in code.split(';') {
            let statement = statement.trim();
            let Some(rest) = ["pub use ", "pub(crate) use ", "pub(super) use "]
                .iter()
                .find_map(|p| statement.strip_prefix(p))
            else {
                continue;
            };
            let rest = rest.strip_prefix("self::").unwrap_or(rest);
            let (child, after) = identifier(rest);
            let mut target = module.clone();
            target.push(child.to_string());
            if !files.contains_key(&target) {
                continue;
            }
            let Some(after) = after.strip_prefix("::") else {
                continue;
            };
            let inner = after.trim().trim_start_matches('{').trim_end_matches('}');
            for item in inner.split(',') {
                let item = item.trim();
                let name = item.rsplit("::").next().unwrap_or(item);
                let name = name.rsplit(" as ").next().unwrap_or(name).trim();
                if !name.is_empty() {
                    map.insert((module.clone(), name.to_string()), target.clone());
                }
            }
        }
    }
    map
}

/// The files `module` (at `path`) names through `crate::`, `super::` and `self::` paths,
/// including each name of a `use ...::{a, b}` group; an item a module re-exports from a child
/// counts as naming the child.
fn references(
    module: &Module,
    path: &Path,
    files: &BTreeMap<Module, PathBuf>,
    reexported: &BTreeMap<(Module, String), Module>,
) -> BTreeSet<Module> {
    let code = code_of(path);
    let mut out = BTreeSet::new();
    let mut resolve = |base: &[String], names: &[&str]| {
        for k in (0..=names.len()).rev() {
            let mut candidate = base.to_vec();
            candidate.extend(names[..k].iter().map(|s| s.to_string()));
            if files.contains_key(&candidate) {
                if let Some(child) = names
                    .get(k)
                    .and_then(|n| reexported.get(&(candidate.clone(), n.to_string())))
                {
                    candidate = child.clone();
                }
                if &candidate != module {
                    out.insert(candidate);
                }
                return;
            }
        }
    };
    for (at, _) in code.match_indices("::") {
        let before = &code[..at];
        let start = before
            .rfind(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .map_or(0, |i| i + 1);
        let head = &before[start..];
        if start > 1 && &code[start - 2..start] == "::" {
            continue; // not the start of a path
        }
        let mut base: Module = match head {
            "crate" => Vec::new(),
            "self" => module.clone(),
            "super" => module[..module.len().saturating_sub(1)].to_vec(),
            _ => continue,
        };
        let mut rest = &code[at + 2..];
        while let Some(tail) = rest.strip_prefix("super::") {
            base.pop();
            rest = tail;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            for item in inner.split(',') {
                let (name, _) = identifier(item.trim());
                resolve(&base, &[name]);
            }
            continue;
        }
        let mut names = Vec::new();
        let mut grouped = false;
        loop {
            let (name, after) = identifier(rest);
            if name.is_empty() {
                break;
            }
            names.push(name);
            match after.strip_prefix("::") {
                Some(next) if !next.starts_with('{') => rest = next,
                Some(next) => {
                    let inner = &next[1..next.find('}').unwrap_or(next.len())];
                    for item in inner.split(',') {
                        let (name, _) = identifier(item.trim());
                        let mut path = names.clone();
                        path.push(name);
                        resolve(&base, &path);
                    }
                    grouped = true;
                    break;
                }
                None => break,
            }
        }
        if !grouped {
            resolve(&base, &names);
        }
    }
    out
}

/// Tarjan's strongly connected components with more than one member.
fn cycles(edges: &BTreeMap<Module, BTreeSet<Module>>) -> Vec<BTreeSet<Module>> {
    struct State<'a> {
        edges: &'a BTreeMap<Module, BTreeSet<Module>>,
        index: BTreeMap<&'a Module, usize>,
        low: BTreeMap<&'a Module, usize>,
        stack: Vec<&'a Module>,
        found: Vec<BTreeSet<Module>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a Module) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        for w in &s.edges[v] {
            if !s.index.contains_key(w) {
                visit(s, w);
                let low = s.low[v].min(s.low[w]);
                s.low.insert(v, low);
            } else if s.stack.contains(&w) {
                let low = s.low[v].min(s.index[w]);
                s.low.insert(v, low);
            }
        }
        if s.low[v] == s.index[v] {
            let mut group = BTreeSet::new();
            while let Some(w) = s.stack.pop() {
                group.insert(w.clone());
                if w == v {
                    break;
                }
            }
            if group.len() > 1 {
                s.found.push(group);
            }
        }
    }
    let mut state = State {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        found: Vec::new(),
    };
    for v in edges.keys() {
        if !state.index.contains_key(v) {
            visit(&mut state, v);
        }
    }
    state.found
}

fn name(module: &Module) -> String {
    if module.is_empty() {
        "<root>".into()
    } else {
        module.join("/")
    }
}

#[test]
fn no_module_cycle_and_no_library_file_over_700_lines() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut problems = Vec::new();
    for root in ["src", "formats/src", "cli/src", "capi/src"] {
        let files = modules(&workspace.join(root));
        if root == "src" || root == "formats/src" {
            for path in files.values() {
                let lines = std::fs::read_to_string(path).unwrap().lines().count();
                if lines > 700 {
                    problems.push(format!("{}: {lines} lines", path.display()));
                }
            }
        }
        let reexported = reexports(&files);
        let edges: BTreeMap<Module, BTreeSet<Module>> = files
            .iter()
            .map(|(module, path)| {
                (
                    module.clone(),
                    references(module, path, &files, &reexported),
                )
            })
            .collect();
        // `TBN_ARCH_EDGES=src` prints that folder's graph, to see what a cycle is made of.
        if std::env::var("TBN_ARCH_EDGES").is_ok_and(|r| r == root) {
            for (module, targets) in &edges {
                let targets: Vec<String> = targets.iter().map(name).collect();
                eprintln!("{} -> {}", name(module), targets.join(", "));
            }
        }
        for group in cycles(&edges) {
            let names: BTreeSet<String> = group.iter().map(name).collect();
            problems.push(format!("{root}: a module cycle {names:?}"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The `pub` item declarations (functions and methods, types, traits, constants, modules; not
/// fields or variants, and not `pub use`, which declares nothing: it names an item counted where
/// it is declared) that a build with the default features compiles in the crate under `root`:
/// unit-test files, the test-hook file `testing.rs` and items under `#[cfg(test)]` or
/// `#[cfg(feature = "testing")]` do not count. Every public item of the crate is counted once.
fn public_declarations(root: &Path) -> Vec<String> {
    let kinds = [
        "fn ",
        "unsafe fn ",
        "struct ",
        "enum ",
        "union ",
        "const ",
        "static ",
        "type ",
        "trait ",
        "mod ",
        "macro ",
    ];
    let mut found = Vec::new();
    for (module, path) in modules(root) {
        let file = path.file_name().unwrap().to_string_lossy();
        if file == "tests.rs" || file == "testing.rs" {
            continue;
        }
        let code = code_of(&path);
        let lines: Vec<&str> = code.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let Some(rest) = line.trim_start().strip_prefix("pub ") else {
                continue;
            };
            if !kinds.iter().any(|k| rest.starts_with(k)) {
                continue;
            }
            let attributes = lines[..i]
                .iter()
                .rev()
                .map(|l| l.trim())
                .take_while(|l| l.starts_with("#[") || l.is_empty());
            let test_only = attributes
                .into_iter()
                .any(|a| a == "#[cfg(test)]" || a == "#[cfg(feature = \"testing\")]");
            if !test_only {
                found.push(format!("{}: {}", name(&module), rest.trim()));
            }
        }
    }
    found
}

#[test]
fn the_library_declares_at_most_140_public_items() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (crate_dir, most) in [("src", 140), ("formats/src", 45)] {
        let found = public_declarations(&root.join(crate_dir));
        if std::env::var_os("TBN_ARCH_PUBLIC").is_some() {
            println!("{crate_dir}: {} public declarations", found.len());
            for item in &found {
                println!("  {item}");
            }
        }
        assert!(
            found.len() <= most,
            "{crate_dir} declares {} public items, more than {most}: make what no user calls \
             pub(crate) (TBN_ARCH_PUBLIC=1 cargo test --test architecture -- --nocapture lists them)",
            found.len()
        );
    }
}
