//! `formation-gs radio scan` / `radio ping URI` without a dongle: one line saying so, exit 1.
//! (On a machine with a Crazyradio attached the commands talk to it instead; then only the
//! bad-URI case below is checked.)

use std::process::Command;

fn formation_gs(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_formation-gs"))
        .args(args)
        .output()
        .unwrap()
}

fn assert_no_dongle_or_real_one(args: &[&str]) {
    let out = formation_gs(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(1) && stderr.contains("no Crazyradio") {
        assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
        assert!(out.stdout.is_empty() || !args.contains(&"ping"));
    } else {
        // A dongle is attached: the command ran against it.
        assert!(
            matches!(out.status.code(), Some(0 | 1)),
            "{args:?}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

#[test]
fn scan_without_a_dongle_says_so() {
    assert_no_dongle_or_real_one(&["radio", "scan"]);
}

#[test]
fn ping_without_a_dongle_says_so() {
    assert_no_dongle_or_real_one(&[
        "radio",
        "ping",
        "radio://0/80/2M/E7E7E7E705",
        "--count",
        "3",
    ]);
}

#[test]
fn ping_with_a_bad_uri_names_the_part() {
    let out = formation_gs(&["radio", "ping", "radio://0/80/3M/E7E7E7E705"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("data rate") && stderr.contains("3M"),
        "{stderr}"
    );
}
