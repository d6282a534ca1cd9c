//! The documentation cannot drift from the code it describes: every relative link resolves,
//! docs/configuration.md's table of keys is the one their definitions make, and the README stays a
//! front door (at most 12 kB); the shell completions, man pages and help examples are made
//! from the same clap definitions that parse the arguments.

mod common;
use common::{scratch, usf};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Markdown files a reader walks through.
fn documents() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = [
        "README.md",
        "CONTRIBUTING.md",
        "BENCHMARKS.md",
        "results/README.md",
        "configs/README.md",
        "scripts/README.md",
    ]
    .iter()
    .map(|f| root().join(f))
    .collect();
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

/// The targets of `[text](target)` and `![alt](target)` outside code spans and blocks.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Drop code spans: a link written in backticks is an example, not a link.
        let plain: String = line
            .split('`')
            .enumerate()
            .filter(|(k, _)| k % 2 == 0)
            .map(|(_, s)| s)
            .collect();
        let mut rest = plain.as_str();
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_string());
            rest = &after[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for doc in documents() {
        let text = std::fs::read_to_string(&doc)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", doc.display()));
        for target in links(&text) {
            if target.contains("://") || target.starts_with("mailto:") || target.starts_with('#') {
                continue;
            }
            let path = target.split('#').next().unwrap();
            let resolved = doc.parent().unwrap().join(path);
            checked += 1;
            if !resolved.exists() {
                broken.push(format!(
                    "{}: {target}",
                    doc.strip_prefix(root()).unwrap().display()
                ));
            }
        }
    }
    println!("{checked} relative links checked");
    assert!(
        checked > 20,
        "only {checked} links found: is the parser broken?"
    );
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn link_parser_sees_links_and_skips_code() {
    let text = "see [a](docs/a.md) and ![f](b.png)\n`[not](x.md)`\n```\n[no](y.md)\n```\n";
    assert_eq!(links(text), vec!["docs/a.md", "b.png"]);
}

/// The table of docs/configuration.md's section "## Every key".
fn documented_table(text: &str) -> String {
    let section = text
        .split("## Every key")
        .nth(1)
        .expect("docs/configuration.md has a section \"## Every key\"");
    let section = section.split("\n## ").next().unwrap();
    section
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .map(|l| format!("{l}\n"))
        .collect()
}

#[test]
fn configuration_doc_has_the_table_the_key_definitions_make() {
    let path = root().join("docs/configuration.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let documented = documented_table(&text);
    let defined = usf::config::keys::markdown_table();
    println!(
        "{} keys documented, {} defined",
        documented.lines().count().saturating_sub(2),
        usf::config::keys::names().len()
    );
    assert!(
        documented == defined,
        "{}'s table of keys is not the one src/config/keys.rs defines; it should read:\n{defined}",
        path.display()
    );
}

#[test]
fn readme_stays_short() {
    let size = std::fs::metadata(Path::new(&root()).join("README.md"))
        .unwrap()
        .len();
    println!("README.md: {size} bytes");
    assert!(
        size <= 12 * 1024,
        "README.md is {size} bytes: move detail into docs/"
    );
}

/// The subcommands a user sees (`usf worker` is hidden).
const SUBCOMMANDS: [&str; 11] = [
    "theory",
    "bench",
    "run",
    "sweep",
    "monitor",
    "merge",
    "plot",
    "compare",
    "refit",
    "completions",
    "man",
];

#[test]
fn every_subcommand_help_ends_with_examples_that_name_it() {
    for sub in SUBCOMMANDS {
        let (code, out, err) = usf(&[sub, "--help"]);
        assert_eq!(code, 0, "usf {sub} --help: {err}");
        let examples = out
            .split("Examples:")
            .nth(1)
            .unwrap_or_else(|| panic!("usf {sub} --help has no examples:\n{out}"));
        assert!(
            examples
                .lines()
                .filter(|l| !l.trim().is_empty())
                .all(|l| l.trim().starts_with(&format!("usf {sub}"))),
            "usf {sub} --help: an example that is not of `usf {sub}`:\n{examples}"
        );
    }
}

#[test]
fn completions_cover_every_subcommand_in_every_shell() {
    for shell in ["bash", "zsh", "fish", "elvish", "powershell"] {
        let (code, out, err) = usf(&["completions", shell]);
        assert_eq!(code, 0, "usf completions {shell}: {err}");
        for sub in SUBCOMMANDS {
            assert!(out.contains(sub), "{shell} completion lacks {sub}");
        }
        assert!(
            !out.contains("A worker process")
                && !out.contains("subcmd__worker")
                && !out.contains("(worker)"),
            "{shell} completion offers the hidden `usf worker`"
        );
    }
    let (code, _, err) = usf(&["completions", "tcsh"]);
    assert_eq!(code, 2, "an unknown shell is a usage error");
    assert!(err.contains("possible values"), "{err}");
}

#[test]
fn man_pages_are_written_for_usf_and_each_subcommand() {
    let dir = scratch("man");
    let (code, out, err) = usf(&["man", "--out", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "usf man: {err}");
    let page = |name: &str| {
        std::fs::read_to_string(dir.join(format!("{name}.1")))
            .unwrap_or_else(|e| panic!("{name}.1: {e}"))
    };
    let top = page("usf");
    assert!(
        top.starts_with(".ie") || top.contains(".TH"),
        "not a man page:\n{top}"
    );
    for sub in SUBCOMMANDS {
        let p = page(&format!("usf-{sub}"));
        assert!(p.contains(".TH"), "usf-{sub}.1 is not a man page");
        assert!(
            out.contains(&format!("usf-{sub}.1")),
            "usf man did not list usf-{sub}.1"
        );
    }
    let run = page("usf-run");
    assert!(
        run.contains("\\-\\-dry\\-run") || run.contains("dry-run"),
        "usf-run.1 lacks --dry-run"
    );
    assert!(
        !dir.join("usf-worker.1").exists(),
        "a page for the hidden worker"
    );
}

/// The README's shell lines in fenced code blocks.
fn readme_shell_lines() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let mut lines = Vec::new();
    let mut inside = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            inside = !inside;
        } else if inside && !line.trim().is_empty() {
            lines.push(line.to_string());
        }
    }
    lines
}

/// Every README line that writes under `~` runs as printed on a fresh account (a scratch
/// HOME with nothing in it), and leaves the file it names.
#[test]
fn readme_lines_that_write_under_home_run_as_printed() {
    let home = scratch("readme-home");
    let bin = Path::new(env!("CARGO_BIN_EXE_usf")).parent().unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let lines: Vec<String> = readme_shell_lines()
        .into_iter()
        .filter(|l| l.contains("~/"))
        .collect();
    assert!(lines.len() >= 4, "the install lines: {lines:?}");
    for line in &lines {
        let out = std::process::Command::new("bash")
            .args(["-c", line])
            .env("HOME", &home)
            .env("PATH", &path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        println!("{line}: exit {:?}", out.status.code());
        assert!(out.status.success(), "{line}: {err}");
        // What the line writes: the target of `>` or of `--out`, below HOME.
        let target = line
            .split_once("> ~/")
            .or_else(|| line.split_once("--out ~/"))
            .map(|(_, t)| t.split_whitespace().next().unwrap().to_string())
            .expect("a line that writes under ~ names its target");
        let written = home.join(&target);
        assert!(
            written.exists(),
            "{line}: {} not written",
            written.display()
        );
        if written.is_file() {
            assert!(
                std::fs::metadata(&written).unwrap().len() > 100,
                "{line}: {} is nearly empty",
                written.display()
            );
        } else {
            assert!(written.join("usf.1").is_file(), "{line}: no usf.1");
        }
    }
}
