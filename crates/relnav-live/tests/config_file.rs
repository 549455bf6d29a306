//! The `--config` file of the `relnav-live` binary: a bad one is one line on
//! stderr naming the file and the key, and exit status 2, before any input
//! is read.

use std::path::PathBuf;
use std::process::{Command, Stdio};

const RIG: &str = r#""requesters_b": [[0.2, 0.3, 0], [0.2, -0.3, 0]], "responders_t": [[0.4, 3.5, 1.7], [-0.6, 3.5, 1.8]]"#;

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("relnav-live-config-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the binary on `config` (reading an empty stdin); returns the exit
/// status and stderr.
fn run_with(name: &str, config: &str) -> (Option<i32>, String, PathBuf) {
    let dir = scratch(name);
    let path = dir.join("live.json");
    std::fs::write(&path, config).unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_relnav-live"))
        .arg("--config")
        .arg(&path)
        .args(["--stdin", "--max-events", "1", "--csv"])
        .arg(dir.join("out.csv"))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8(output.stderr).unwrap();
    (output.status.code(), stderr, path)
}

#[test]
fn a_list_where_a_settings_section_belongs_is_refused_naming_the_section() {
    for (name, section, value) in [
        ("filter", "filter", r#""filter": [1, 2]"#),
        ("noise", "noise", r#""noise": [0.1]"#),
        ("initial", "initial", r#""initial": []"#),
        ("gate", "filter.gate", r#""filter": {"gate": [0.9, 0.9]}"#),
    ] {
        let (status, stderr, path) = run_with(name, &format!("{{{RIG}, {value}}}"));
        assert_eq!(status, Some(2), "{section}: {stderr}");
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(lines.len(), 1, "{section}: {stderr}");
        let expected = format!(
            "relnav-live: {}: {section}: expected a mapping of keys, got a list of",
            path.display()
        );
        assert!(lines[0].starts_with(&expected), "{}", lines[0]);
    }
}

#[test]
fn a_list_for_the_whole_configuration_is_refused() {
    let (status, stderr, path) = run_with("whole", "[[[0.2, 0.3, 0]], [[0.4, 3.5, 1.7]]]");
    assert_eq!(status, Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.starts_with(&format!(
        "relnav-live: {}: expected a mapping of keys, got a list of 2",
        path.display()
    )));
}

#[test]
fn a_configuration_of_mappings_runs() {
    let (status, stderr, _) = run_with("good", &format!(r#"{{{RIG}, "filter": {{"lag": 0.2}}}}"#));
    assert_eq!(status, Some(0), "{stderr}");
}
