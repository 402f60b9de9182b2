//! The codebase's shape, checked: no import circle between source files, no source file over
//! 800 lines, no function over 150 lines.
//!
//! The import graph has a node per file under `src/` and an edge from a file to every file
//! whose module it names (`crate::…`, `super::…`, `self::…` and child-module paths, in `use`
//! trees and in code). A module's use of its own ancestors (`super::`, the parent's items) is
//! the ordinary way down a module tree and is not an edge; everything else is. A circle is a
//! strongly connected component of more than one file.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::common::repo;

/// The text of a Rust file with comments, string and char literals blanked (newlines kept, so
/// line numbers stay).
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let blank = |out: &mut Vec<u8>, s: &[u8]| {
        out.extend(s.iter().map(|&c| if c == b'\n' { b'\n' } else { b' ' }))
    };
    let mut i = 0;
    while i < b.len() {
        let rest = &b[i..];
        if rest.starts_with(b"//") {
            let end = rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
            blank(&mut out, &rest[..end]);
            i += end;
        } else if rest.starts_with(b"/*") {
            let (mut depth, mut j) = (1, 2);
            while j < rest.len() && depth > 0 {
                if rest[j..].starts_with(b"/*") {
                    depth += 1;
                    j += 2;
                } else if rest[j..].starts_with(b"*/") {
                    depth -= 1;
                    j += 2;
                } else {
                    j += 1;
                }
            }
            blank(&mut out, &rest[..j]);
            i += j;
        } else if let Some(len) = raw_string_len(b, i) {
            blank(&mut out, &b[i..i + len]);
            i += len;
        } else if rest[0] == b'"' {
            let mut j = 1;
            while j < rest.len() && rest[j] != b'"' {
                j += if rest[j] == b'\\' { 2 } else { 1 };
            }
            let end = (j + 1).min(rest.len());
            blank(&mut out, &rest[..end]);
            i += end;
        } else if let Some(len) = char_literal_len(rest) {
            blank(&mut out, &rest[..len]);
            i += len;
        } else {
            out.push(rest[0]);
            i += 1;
        }
    }
    String::from_utf8(out).expect("blanking keeps UTF-8 boundaries of the code")
}

/// The length of a raw string literal (`r"…"`, `r#"…"#`, `br"…"`) starting at `i`.
fn raw_string_len(b: &[u8], i: usize) -> Option<usize> {
    if i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_') {
        return None;
    }
    let mut j = i;
    if b.get(j) == Some(&b'b') {
        j += 1;
    }
    if b.get(j) != Some(&b'r') {
        return None;
    }
    j += 1;
    let hashes = b[j..].iter().take_while(|&&c| c == b'#').count();
    j += hashes;
    if b.get(j) != Some(&b'"') {
        return None;
    }
    let mut close = vec![b'"'];
    close.extend(std::iter::repeat_n(b'#', hashes));
    let body = j + 1;
    let end = b[body..]
        .windows(close.len())
        .position(|w| w == close.as_slice())
        .map_or(b.len(), |p| body + p + close.len());
    Some(end - i)
}

/// The length of a char literal at the start of `rest` ('a', '\n', '\u{..}'), not a lifetime.
fn char_literal_len(rest: &[u8]) -> Option<usize> {
    if rest[0] != b'\'' || rest.len() < 3 {
        return None;
    }
    if rest[1] == b'\\' {
        let close = rest[2..].iter().take(10).position(|&c| c == b'\'')?;
        return Some(close + 3);
    }
    // one (possibly multi-byte) character, then the closing quote
    let width = match rest[1] {
        c if c < 0x80 => 1,
        c if c >= 0xF0 => 4,
        c if c >= 0xE0 => 3,
        _ => 2,
    };
    (rest.get(1 + width) == Some(&b'\'')).then_some(width + 2)
}

/// Every `.rs` file below `dir`.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|e| e == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The module path of a file under `src/` (`src/a/b.rs`, `src/a/b/mod.rs` → [a, b]).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The paths a `use` tree names, expanded (`a::{b::C, d}` → `a::b::C`, `a::d`).
fn expand_use_tree(tree: &str) -> Vec<String> {
    let tree: String = tree.split_whitespace().collect();
    let Some(open) = tree.find('{') else {
        return vec![tree.split(" as ").next().unwrap_or(&tree).to_string()];
    };
    let prefix = &tree[..open];
    let close = tree.rfind('}').unwrap_or(tree.len());
    let inner = &tree[open + 1..close];
    let (mut parts, mut depth, mut start) = (Vec::new(), 0, 0);
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    parts
        .into_iter()
        .filter(|p| !p.is_empty())
        .flat_map(|p| expand_use_tree(&format!("{prefix}{p}")))
        .collect()
}

/// The module paths a file refers to (not yet resolved to files).
fn referenced_paths(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    let mut i = 0;
    while let Some(p) = code[i..].find("use ") {
        let at = i + p;
        i = at + 4;
        let word_start =
            at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        if !word_start {
            continue;
        }
        if let Some(end) = code[at..].find(';') {
            let tree = &code[at + 4..at + end];
            if tree.contains("::") || !tree.contains(' ') {
                out.extend(expand_use_tree(tree));
            }
        }
    }
    // paths in code: crate::a::b, super::a, self::a
    for start in ["crate::", "super::", "self::"] {
        let mut j = 0;
        while let Some(p) = code[j..].find(start) {
            let at = j + p;
            j = at + start.len();
            if at > 0
                && (bytes[at - 1].is_ascii_alphanumeric()
                    || bytes[at - 1] == b'_'
                    || bytes[at - 1] == b':')
            {
                continue;
            }
            let end = code[at..]
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .map_or(code.len(), |e| at + e);
            out.push(code[at..end].trim_end_matches(':').to_string());
        }
    }
    out
}

/// The file a path names from module `here`, with the modules that exist: the longest prefix
/// of its absolute module path that is a file.
fn resolve(
    path: &str,
    here: &[String],
    children: &BTreeSet<Vec<String>>,
    files: &BTreeMap<Vec<String>, PathBuf>,
) -> Option<Vec<String>> {
    let segments: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let mut absolute: Vec<String> = Vec::new();
    let mut rest = segments.as_slice();
    match rest.first() {
        Some(&"crate") => rest = &rest[1..],
        Some(&"super") => {
            absolute = here.to_vec();
            while rest.first() == Some(&"super") {
                absolute.pop();
                rest = &rest[1..];
            }
        }
        Some(&"self") => {
            absolute = here.to_vec();
            rest = &rest[1..];
        }
        Some(first) => {
            // a child module of this one (`use modes::…` after `mod modes;`)
            let mut child = here.to_vec();
            child.push(first.to_string());
            if !children.contains(&child) {
                return None;
            }
            absolute = here.to_vec();
        }
        None => return None,
    }
    absolute.extend(rest.iter().map(|s| s.to_string()));
    (0..=absolute.len())
        .rev()
        .map(|k| absolute[..k].to_vec())
        .find(|m| files.contains_key(m))
}

/// The import graph of `src/` (edges to a file's own ancestors dropped).
fn import_graph(src: &Path) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let files: BTreeMap<Vec<String>, PathBuf> = rust_files(src)
        .into_iter()
        .filter(|f| !f.ends_with("main.rs"))
        .map(|f| (module_of(src, &f), f))
        .collect();
    let children: BTreeSet<Vec<String>> = files.keys().cloned().collect();
    let mut graph = BTreeMap::new();
    for (module, file) in &files {
        let code = code_only(&std::fs::read_to_string(file).unwrap());
        let mut edges = BTreeSet::new();
        for path in referenced_paths(&code) {
            if let Some(target) = resolve(&path, module, &children, &files) {
                let ancestor = target.len() < module.len() && module.starts_with(&target);
                if &target != module && !ancestor {
                    edges.insert(target);
                }
            }
        }
        graph.insert(module.clone(), edges);
    }
    graph
}

/// The strongly connected components of more than one node (Tarjan).
fn circles(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<Vec<Vec<String>>> {
    struct Tarjan<'a> {
        graph: &'a BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        index: BTreeMap<&'a Vec<String>, usize>,
        low: BTreeMap<&'a Vec<String>, usize>,
        stack: Vec<&'a Vec<String>>,
        on_stack: BTreeSet<&'a Vec<String>>,
        next: usize,
        out: Vec<Vec<Vec<String>>>,
    }
    impl<'a> Tarjan<'a> {
        fn visit(&mut self, v: &'a Vec<String>) {
            self.index.insert(v, self.next);
            self.low.insert(v, self.next);
            self.next += 1;
            self.stack.push(v);
            self.on_stack.insert(v);
            for w in self.graph.get(v).into_iter().flatten() {
                let Some((w, _)) = self.graph.get_key_value(w) else {
                    continue;
                };
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let low = self.low[v].min(self.low[w]);
                    self.low.insert(v, low);
                } else if self.on_stack.contains(w) {
                    let low = self.low[v].min(self.index[w]);
                    self.low.insert(v, low);
                }
            }
            if self.low[v] == self.index[v] {
                let mut component = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on_stack.remove(w);
                    component.push(w.clone());
                    if w == v {
                        break;
                    }
                }
                if component.len() > 1 {
                    self.out.push(component);
                }
            }
        }
    }
    let mut t = Tarjan {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: vec![],
        on_stack: BTreeSet::new(),
        next: 0,
        out: vec![],
    };
    for v in graph.keys() {
        if !t.index.contains_key(v) {
            t.visit(v);
        }
    }
    t.out
}

/// (name, first line, length in lines) of every `fn` with a body in a file.
fn function_lengths(code: &str) -> Vec<(String, usize, usize)> {
    let bytes = code.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while let Some(p) = code[i..].find("fn ") {
        let at = i + p;
        i = at + 3;
        if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_') {
            continue;
        }
        let name: String = code[at + 3..]
            .trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            continue;
        }
        // the body: the first `{` outside parentheses and brackets, unless a `;` comes first
        let (mut j, mut depth) = (at, 0i32);
        let body = loop {
            match bytes.get(j) {
                None => break None,
                Some(b'(' | b'[') => depth += 1,
                Some(b')' | b']') => depth -= 1,
                Some(b'{') if depth == 0 => break Some(j),
                Some(b';') if depth == 0 => break None,
                _ => {}
            }
            j += 1;
        };
        let Some(open) = body else { continue };
        let (mut k, mut braces) = (open, 0i32);
        while k < bytes.len() {
            match bytes[k] {
                b'{' => braces += 1,
                b'}' => {
                    braces -= 1;
                    if braces == 0 {
                        break;
                    }
                }
                _ => {}
            }
            k += 1;
        }
        let first = code[..at].matches('\n').count() + 1;
        let last = code[..k.min(code.len())].matches('\n').count() + 1;
        out.push((name, first, last - first + 1));
    }
    out
}

#[test]
fn no_import_circle_between_source_files() {
    let graph = import_graph(&repo().join("src"));
    assert!(graph.len() > 50, "the scan found {} files", graph.len());
    let found = circles(&graph);
    let shown: Vec<String> = found
        .iter()
        .map(|c| {
            c.iter()
                .map(|m| m.join("::"))
                .collect::<Vec<_>>()
                .join(" <-> ")
        })
        .collect();
    assert!(found.is_empty(), "import circles:\n{}", shown.join("\n"));
}

/// The circle check sees one: a module and another's child that use each other (a path in code
/// and a grouped `use`), and not a child's use of its parent or a path in a comment or string.
#[test]
fn the_circle_check_finds_a_planted_circle() {
    let dir = crate::common::tempdir().unwrap();
    let src = dir.path().join("src");
    std::fs::create_dir_all(src.join("a")).unwrap();
    std::fs::write(src.join("lib.rs"), "pub mod a;\npub mod b;\n").unwrap();
    std::fs::write(
        src.join("a/mod.rs"),
        "pub mod c;\nuse crate::b::X;\n// crate::c\n",
    )
    .unwrap();
    std::fs::write(
        src.join("a/c.rs"),
        "use super::Y; // the parent: not an edge\nfn g() -> crate::b::W { todo!() }\n",
    )
    .unwrap();
    std::fs::write(
        src.join("b.rs"),
        "use crate::{a::{c::Z}, b};\nfn f() { let s = \"crate::lib\"; }\n",
    )
    .unwrap();
    let graph = import_graph(&src);
    let found = circles(&graph);
    assert_eq!(found.len(), 1, "{graph:?}");
    let mut names: Vec<String> = found[0].iter().map(|m| m.join("::")).collect();
    names.sort();
    assert_eq!(names, ["a::c", "b"]);
}

#[test]
fn no_source_file_over_800_lines_and_no_function_over_150() {
    let root = repo();
    let mut long_files = Vec::new();
    let mut long_functions = Vec::new();
    for dir in ["src", "tests", "benches"] {
        for file in rust_files(&root.join(dir)) {
            let text = std::fs::read_to_string(&file).unwrap();
            let rel = file.strip_prefix(&root).unwrap().display().to_string();
            let lines = text.lines().count();
            if lines > 800 {
                long_files.push(format!("{rel}: {lines} lines"));
            }
            for (name, line, len) in function_lengths(&code_only(&text)) {
                if len > 150 {
                    long_functions.push(format!("{rel}:{line} fn {name}: {len} lines"));
                }
            }
        }
    }
    assert!(
        long_files.is_empty() && long_functions.is_empty(),
        "files over 800 lines:\n{}\nfunctions over 150 lines:\n{}",
        long_files.join("\n"),
        long_functions.join("\n")
    );
}

/// The length scan counts a planted function's lines, skips braces in strings and comments,
/// and ignores a declaration without a body.
#[test]
fn the_length_check_measures_functions() {
    let text = "trait T { fn decl(&self); }\nfn planted() {\n    let s = \"}\";\n    // }\n    let c = '}';\n    if true { 1 } else { 2 };\n}\n";
    let lengths = function_lengths(&code_only(text));
    assert_eq!(lengths, vec![("planted".to_string(), 2, 6)]);
}
