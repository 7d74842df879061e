//! The command examples of the README and the user guide name real subcommands and options:
//! every `diffmorl …` line of their shell blocks is checked against that subcommand's
//! `--help`, so the documentation cannot drift from the command line.

use super::*;

/// The `diffmorl …` command lines of the shell blocks of `text`, continuations joined and
/// comments dropped.
fn documented_commands(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_shell = false;
    let mut pending = String::new();
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with("```") {
            in_shell = !in_shell && (t == "```bash" || t == "```sh");
            continue;
        }
        if !in_shell {
            continue;
        }
        let code = match t.find(" #") {
            Some(i) => &t[..i],
            None => t,
        };
        pending.push_str(code.trim_end_matches('\\').trim());
        pending.push(' ');
        if code.ends_with('\\') {
            continue;
        }
        let command = std::mem::take(&mut pending);
        let command = command.trim();
        if let Some(rest) = command.strip_prefix("diffmorl ") {
            out.push(rest.to_string());
        }
    }
    out
}

/// The subcommand words of a documented command (alternatives `a|b` expanded) and its
/// `--options`.
fn subcommands_and_options(command: &str) -> (Vec<Vec<String>>, Vec<String>) {
    let mut paths: Vec<Vec<String>> = vec![Vec::new()];
    let mut options = Vec::new();
    let mut words_done = false;
    for token in command.split_whitespace() {
        let bare = token.trim_matches(|c| c == '[' || c == ']');
        if let Some(opt) = bare.strip_prefix("--") {
            words_done = true;
            let name = opt.split(['=', '[', ']']).next().unwrap_or("");
            if !name.is_empty() {
                options.push(format!("--{name}"));
            }
            continue;
        }
        let is_word = bare
            .split('|')
            .all(|w| !w.is_empty() && w.chars().all(|c| c.is_ascii_lowercase() || c == '-'));
        if words_done || !is_word || token.starts_with('[') {
            words_done = true;
            continue;
        }
        paths = paths
            .into_iter()
            .flat_map(|p| {
                bare.split('|').map(move |w| {
                    let mut q = p.clone();
                    q.push(w.to_string());
                    q
                })
            })
            .collect();
    }
    (paths, options)
}

#[test]
fn documented_commands_name_real_subcommands_and_options() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut pages = vec![root.join("README.md")];
    for dir in ["docs/guide", "docs/guide/methods"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "md") {
                pages.push(p);
            }
        }
    }
    let mut checked = 0;
    let mut wrong = Vec::new();
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap();
        for command in documented_commands(&text) {
            let (paths, options) = subcommands_and_options(&command);
            for path in paths {
                let mut args: Vec<&str> = path.iter().map(String::as_str).collect();
                args.push("--help");
                let o = run(&args);
                let help = String::from_utf8_lossy(&o.stdout);
                if !o.status.success() {
                    wrong.push(format!(
                        "{}: `diffmorl {}` is not a command",
                        page.display(),
                        path.join(" ")
                    ));
                    continue;
                }
                for opt in &options {
                    if !help
                        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
                        .any(|w| w == opt)
                    {
                        wrong.push(format!(
                            "{}: `diffmorl {}` has no option {opt}",
                            page.display(),
                            path.join(" ")
                        ));
                    }
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 30, "only {checked} documented commands found");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn documented_commands_are_parsed_as_written() {
    let text =
        "```bash\ndiffmorl experiment run|list A.toml --out D \\\n  [--jobs 2]  # note\n```\n";
    let commands = documented_commands(text);
    assert_eq!(commands, ["experiment run|list A.toml --out D [--jobs 2]"]);
    let (paths, options) = subcommands_and_options(&commands[0]);
    assert_eq!(
        paths,
        [vec!["experiment", "run"], vec!["experiment", "list"]]
    );
    assert_eq!(options, ["--out", "--jobs"]);
}

#[test]
fn the_configuration_page_lists_every_key_of_every_method() {
    // docs/guide/configuration.md holds, between `<!-- keys: ARGS -->` and `<!-- /keys -->`,
    // the table `diffmorl methods --keys ARGS` prints: one block per registered method
    // (ARGS its name), and more with `--set` overrides (a chosen DiT's keys).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let page = std::fs::read_to_string(root.join("docs/guide/configuration.md")).unwrap();
    let methods = run(&["methods"]);
    assert!(methods.status.success());
    let names: Vec<String> = String::from_utf8_lossy(&methods.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect();
    assert!(names.len() >= 7, "{names:?}");
    let blocks: Vec<(&str, &str)> = page
        .split("<!-- keys: ")
        .skip(1)
        .map(|rest| {
            let (args, rest) = rest
                .split_once(" -->\n")
                .expect("a keys marker ends with -->");
            let (block, _) = rest
                .split_once("<!-- /keys -->")
                .expect("a keys block is closed");
            (args, block)
        })
        .collect();
    let mut wrong = Vec::new();
    for name in &names {
        if !blocks.iter().any(|(args, _)| args == name) {
            wrong.push(format!(
                "no block for {name}: `diffmorl methods --keys {name}`"
            ));
        }
    }
    for (args, block) in &blocks {
        let mut argv = vec!["methods", "--keys"];
        argv.extend(args.split_whitespace());
        let o = run(&argv);
        assert!(
            o.status.success(),
            "{args}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let table = String::from_utf8_lossy(&o.stdout);
        if *block != table {
            wrong.push(format!(
                "stale block `{args}`; replace it with `diffmorl methods --keys {args}`:\n{table}"
            ));
        }
    }
    assert!(
        wrong.is_empty(),
        "docs/guide/configuration.md: {}",
        wrong.join("\n")
    );
}

#[test]
fn an_unknown_method_s_keys_are_refused_with_the_known_names() {
    let o = run(&["methods", "--keys", "ppo"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unknown algorithm 'ppo'") && err.contains("diffmorl"),
        "{err}"
    );
    let o = run(&["methods", "--keys", "bc", "--set", "learning_rate=-1"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("learning_rate") && err.lines().count() == 1,
        "{err}"
    );
}
