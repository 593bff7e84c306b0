//! Real processes over iceoryx2: the server (this binary re-run as a child, serving the
//! test-only bending plant of tests/ipc_support through the same `serve_with_plant` the CLI
//! uses) and controllers as separate processes, each test with its own instance and iceoryx2
//! prefix, every wait bounded, no timing asserted.

mod ipc_support;

use ipc_support::procs::{assert_silent_then_served, kill9, value, wait, Scope};
use std::time::Duration;

/// Child-process entry point (see tests/ipc_support `roles`); does nothing in a normal run.
#[test]
#[ignore = "entry point of the child processes the other tests start"]
fn child_entry() {
    ipc_support::roles::run();
}

/// A controller sends a NaN deflection in its answer to state 20 (lockstep, 100 steps): the
/// server rejects and counts exactly that one input, flags the next state, and finishes cleanly.
#[test]
fn nan_input_rejected_and_counted() {
    let sc = Scope::new("nan");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "mode = \"lockstep\"\nduration_s = 1.0".into(),
        )],
    );
    let ctl = sc.spawn("controller", &[("AEROPLANT_TEST_NAN_AT", "20".into())]);
    let s = wait(server, 60.0, "server");
    let c = wait(ctl, 60.0, "controller");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_eq!(c.code, Some(0), "{}", c.stderr);
    let r = sc.report("server.json");
    assert_eq!(r["counters"]["inputs_rejected"], 1);
    assert_eq!(r["steps"], 100);
    assert_eq!(
        value(&c.stdout, "saw_rejected").as_deref(),
        Some("1"),
        "{}",
        c.stdout
    );
}

/// A controller killed with SIGKILL leaves the realtime server running; the server flags it
/// silent; a restarted controller with the same id is served again (it sees the silent flag
/// clear after its answers) and the server exits 0 at its duration.
#[test]
fn killed_controller_flagged_and_restarted_one_served() {
    let sc = Scope::new("kill-ctl");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "duration_s = 6.0\ntimer_floor_s = 0.1\n[server.controllers]\nsilent_after_s = 0.2"
                .into(),
        )],
    );
    let first = sc.spawn(
        "controller",
        &[("AEROPLANT_TEST_CONTROLLER_ID", "5".into())],
    );
    std::thread::sleep(Duration::from_millis(1500));
    kill9(first);
    std::thread::sleep(Duration::from_millis(800));
    let second = sc.spawn(
        "controller",
        &[
            ("AEROPLANT_TEST_CONTROLLER_ID", "5".into()),
            ("AEROPLANT_TEST_RUN_S", "2.0".into()),
        ],
    );
    let c = wait(second, 30.0, "restarted controller");
    let s = wait(server, 60.0, "server");
    assert_eq!(c.code, Some(0), "{}", c.stderr);
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_silent_then_served(&c, &sc.report("server.json"), 5);
}

/// A server killed with SIGKILL leaves stale iceoryx2 resources (its state publisher under
/// `max_publishers(1)`); a new server on the same instance cleans them up and runs to the end.
#[test]
fn killed_server_followed_by_clean_start() {
    let sc = Scope::new("kill-srv");
    let first = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "duration_s = 60.0\ntimer_floor_s = 0.1".into(),
        )],
    );
    // Wait until it publishes: a controller that answers one state.
    let probe = sc.spawn("controller", &[("AEROPLANT_TEST_EXIT_AFTER", "1".into())]);
    let p = wait(probe, 30.0, "probe controller");
    assert_eq!(
        value(&p.stdout, "answered").as_deref(),
        Some("1"),
        "{}",
        p.stderr
    );
    kill9(first);
    let second = sc.spawn(
        "server",
        &[
            (
                "AEROPLANT_TEST_SERVER_TOML",
                "mode = \"fast\"\nduration_s = 1.0".into(),
            ),
            ("AEROPLANT_TEST_REPORT", "second.json".into()),
        ],
    );
    let s = wait(second, 60.0, "second server");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_eq!(sc.report("second.json")["steps"], 100);
}

fn lockstep_stream(sc: &Scope, file: &str) -> String {
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "mode = \"lockstep\"\nduration_s = 2.0".into(),
        )],
    );
    let ctl = sc.spawn("controller", &[("AEROPLANT_TEST_RECORD", file.into())]);
    let s = wait(server, 60.0, "server");
    let c = wait(ctl, 60.0, "controller");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_eq!(c.code, Some(0), "{}", c.stderr);
    std::fs::read_to_string(sc.dir.join(file)).unwrap()
}

/// Two lockstep runs with the same deterministic controller give the same state stream bit for
/// bit (tip and nodal displacements, applied deflections of all 200 steps).
#[test]
fn lockstep_same_stream_twice() {
    let sc = Scope::new("lockstep");
    let a = lockstep_stream(&sc, "a.txt");
    let b = lockstep_stream(&sc, "b.txt");
    assert_eq!(a.lines().count(), 200);
    assert_eq!(a, b);
}

/// A controller built against another message layout (same type name, other size) is refused
/// when it opens the input service, with a message that says so.
#[test]
fn other_layout_refused_with_clear_message() {
    let sc = Scope::new("layout");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "duration_s = 30.0\ntimer_floor_s = 0.1".into(),
        )],
    );
    // Let the server create its services first (a probe controller answering once).
    let probe = sc.spawn("controller", &[("AEROPLANT_TEST_EXIT_AFTER", "1".into())]);
    wait(probe, 30.0, "probe");
    let old = wait(sc.spawn("wrong-layout", &[]), 30.0, "old controller");
    kill9(server);
    assert_eq!(
        old.code,
        Some(3),
        "stdout {} stderr {}",
        old.stdout,
        old.stderr
    );
    assert!(
        old.stderr.contains("another message layout"),
        "{}",
        old.stderr
    );
    assert!(
        old.stderr.contains("aeroplant::Input::v1"),
        "{}",
        old.stderr
    );
}

/// Measurement, not a check: a realtime run (default 60 s, `AEROPLANT_RT_SECONDS`) of the
/// test-only plant with one controller, printing the server's JSON report (step, lateness,
/// round trip and the timer floor measured in the same run).
/// `cargo test --test ipc_processes realtime_run_report -- --ignored --nocapture`
#[test]
#[ignore = "a minute-long measurement; run by hand (see doc comment)"]
fn realtime_run_report() {
    let secs: f64 = std::env::var("AEROPLANT_RT_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60.0);
    let sc = Scope::new("rt-report");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            format!("duration_s = {secs}\ntimer_floor_s = 5.0"),
        )],
    );
    let ctl = sc.spawn(
        "controller",
        &[("AEROPLANT_TEST_RUN_S", format!("{}", secs + 30.0))],
    );
    let s = wait(server, secs + 120.0, "server");
    let c = wait(ctl, 60.0, "controller");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    println!(
        "controller: {}",
        c.stdout
            .lines()
            .filter(|l| l.contains('='))
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "{}",
        serde_json::to_string_pretty(&sc.report("server.json")).unwrap()
    );
}

/// The environment record says what the kernel granted, read back, not what was asked for
/// (sched_setaffinity(2) and sched_getaffinity(2) per thread; mlockall(2); `VmLck` of
/// proc(5)). A 1 s realtime run asking for locked memory and for every CPU this test may use
/// reports: with the lock granted, locked memory, the heap kept and 512 KiB of stack faulted in,
/// and no major fault in the step loop (or, refused, the refusal in words); the step thread on
/// the last CPU alone and the helpers on the others (config/README.md, `cpu_affinity`), the
/// report thread then polling (src/timing/writer.rs); the
/// floor measured during serving on the step thread's CPU, with ticks recorded.
#[test]
fn environment_record_reports_grants() {
    let cpus = aeroplant::timing::env::current_affinity();
    let list = cpus
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let sc = Scope::new("env-record");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            format!(
                "duration_s = 1.0\ntimer_floor_s = 0.2\nspin_us = 200.0\nlock_memory = true\ncpu_affinity = [{list}]"
            ),
        )],
    );
    let s = wait(server, 60.0, "server");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    let r = sc.report("server.json");
    let e = &r["environment"];
    let refused = e["refused"].to_string();
    if e["mlockall_granted"] == true {
        assert_eq!(e["memory_locked"], true, "{e}");
        assert!(e["memory_locked_kib"].as_u64().unwrap() > 0, "{e}");
        assert_eq!(e["heap_trim_disabled"], true, "{e}");
        assert_eq!(e["stack_prefaulted_kib"], 512, "{e}");
        assert_eq!(
            r["step_loop_usage"]["major_faults"], 0,
            "{}",
            r["step_loop_usage"]
        );
    } else {
        assert!(refused.contains("mlockall"), "{e}");
    }
    let as_vec = |v: &serde_json::Value| -> Vec<usize> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap() as usize)
            .collect()
    };
    let step = as_vec(&e["step_thread_cpu_affinity"]);
    let helpers = as_vec(&e["helper_cpu_affinity"]);
    let last = *cpus.last().unwrap();
    assert_eq!(step, vec![last], "{e}");
    if cpus.len() >= 2 {
        assert_eq!(helpers, cpus[..cpus.len() - 1].to_vec(), "{e}");
        assert_eq!(e["report_thread_polls"], true, "{e}");
    } else {
        assert_eq!(helpers, vec![last], "{e}");
        assert_eq!(e["report_thread_polls"], false, "{e}");
    }
    assert_eq!(as_vec(&r["concurrent_floor"]["cpu_affinity"]), step);
    let cf = &r["histograms"]["floor_concurrent_lateness_us"];
    assert!(cf["count"].as_u64().unwrap() > 0, "{cf}");
    assert!(r["lateness_over_concurrent_floor"].get("p99").is_some());
    assert!(r["step_loop_usage"]["minor_faults"].is_u64());
}

/// SIGTERM (as Ctrl-C's SIGINT) ends a realtime server cleanly: it finishes the current step,
/// publishes a final state flagged shutting down (the controller sees it and stops), writes
/// its report with stop reason `signal` and exits 0.
#[test]
fn sigterm_shuts_down_cleanly() {
    let sc = Scope::new("sigterm");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "duration_s = 120.0\ntimer_floor_s = 0.1".into(),
        )],
    );
    let ctl = sc.spawn("controller", &[("AEROPLANT_TEST_RUN_S", "60".into())]);
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: plain kill(2) on our own child's pid.
    let rc = unsafe { libc::kill(server.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0);
    let s = wait(server, 30.0, "server after SIGTERM");
    let c = wait(ctl, 30.0, "controller");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_eq!(c.code, Some(0), "{}", c.stderr);
    let answered: u64 = value(&c.stdout, "answered").unwrap().parse().unwrap();
    assert!(answered > 0);
    let r = sc.report("server.json");
    assert_eq!(r["stop_reason"], "signal");
    assert!(r["steps"].as_u64().unwrap() < 12_000, "{}", r["steps"]);
}

fn wait_for_file(scope: &Scope, name: &str, secs: f64) {
    let t0 = std::time::Instant::now();
    while !scope.dir.join(name).exists() {
        assert!(
            t0.elapsed().as_secs_f64() < secs,
            "{name} did not appear within {secs} s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Lockstep, a controller whose every input carries a wrong layout version (issue 18, bug 4):
/// by the answer rule its rejected inputs answer their steps, so the run does not hang; every
/// rejection is counted under `layout_version`, for the run and for controller 7, and each
/// state reaches the controller once (no re-sent initial state).
#[test]
fn lockstep_wrong_layout_inputs_answer_and_are_counted() {
    let sc = Scope::new("ls-layout");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "mode = \"lockstep\"\nduration_s = 0.5\n[server.controllers]\nlockstep_timeout_s = 20.0"
                .into(),
        )],
    );
    let bad = aeroplant::ipc::LAYOUT_VERSION + 1;
    let ctl = sc.spawn(
        "controller",
        &[
            ("AEROPLANT_TEST_CONTROLLER_ID", "7".into()),
            ("AEROPLANT_TEST_LAYOUT", bad.to_string()),
        ],
    );
    let s = wait(server, 60.0, "server");
    let c = wait(ctl, 60.0, "controller");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_eq!(c.code, Some(0), "{}", c.stderr);
    let r = sc.report("server.json");
    assert_eq!(r["steps"], 50);
    // Answers to states 0..=49 were drained before steps 1..=50.
    assert_eq!(r["counters"]["inputs_rejected"], 50, "{r}");
    assert_eq!(
        r["counters"]["inputs_rejected_by_reason"]["layout_version"], 50,
        "{r}"
    );
    assert_eq!(r["counters"]["inputs_accepted"], 0);
    assert_eq!(r["controllers"][0]["id"], 7);
    assert_eq!(
        r["controllers"][0]["rejected_by_reason"]["layout_version"], 50,
        "{r}"
    );
    assert_eq!(
        r["controllers"][0]["rejected_by_reason"]["non_finite"], 0,
        "{r}"
    );
    assert_eq!(value(&c.stdout, "duplicates").as_deref(), Some("0"));
    let answered: u64 = value(&c.stdout, "answered").unwrap().parse().unwrap();
    assert!((50..=51).contains(&answered), "{}", c.stdout);
}

/// Lockstep, a wrong-layout controller that stops answering after 24 inputs: the timeout names
/// the step it waited for and what the controller's inputs were, and why they were rejected.
#[test]
fn lockstep_timeout_names_the_rejections() {
    let sc = Scope::new("ls-layout-to");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "mode = \"lockstep\"\nduration_s = 1.0\n[server.controllers]\nlockstep_timeout_s = 1.0"
                .into(),
        )],
    );
    let l = aeroplant::ipc::LAYOUT_VERSION;
    let ctl = sc.spawn(
        "controller",
        &[
            ("AEROPLANT_TEST_CONTROLLER_ID", "7".into()),
            ("AEROPLANT_TEST_LAYOUT", (l + 1).to_string()),
            ("AEROPLANT_TEST_EXIT_AFTER", "24".into()),
        ],
    );
    let s = wait(server, 60.0, "server");
    let c = wait(ctl, 60.0, "controller");
    assert_eq!(c.code, Some(0), "{}", c.stderr);
    assert_eq!(s.code, Some(2), "{}", s.stderr);
    for part in [
        "controller 7 did not answer step 24".to_string(),
        "last answered step 23".into(),
        "0 input(s) accepted, 24 rejected (24 layout_version".into(),
        format!("layout version {}, expected {l}", l + 1),
    ] {
        assert!(s.stderr.contains(&part), "{part:?} not in {}", s.stderr);
    }
}

/// Lockstep, a controller SIGKILLed while the server waits for its answer and restarted with
/// the same id (issue 18, bug 5): the restarted one gets the pending state and the run goes
/// on to its end.
#[test]
fn lockstep_restarted_controller_picks_up_the_run() {
    let sc = Scope::new("ls-restart");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "mode = \"lockstep\"\nduration_s = 2.0\n[server.controllers]\nlockstep_timeout_s = 30.0"
                .into(),
        )],
    );
    let first = sc.spawn(
        "controller",
        &[
            ("AEROPLANT_TEST_CONTROLLER_ID", "5".into()),
            ("AEROPLANT_TEST_HANG_AT", "50".into()),
        ],
    );
    wait_for_file(&sc, "hung-5", 30.0);
    kill9(first);
    let second = sc.spawn(
        "controller",
        &[
            ("AEROPLANT_TEST_CONTROLLER_ID", "5".into()),
            ("AEROPLANT_TEST_RUN_S", "40".into()),
        ],
    );
    let s = wait(server, 60.0, "server");
    let c = wait(second, 60.0, "restarted controller");
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    assert_eq!(c.code, Some(0), "{}", c.stderr);
    let r = sc.report("server.json");
    assert_eq!(r["steps"], 200);
    assert!(r["counters"]["rejoins"].as_u64().unwrap() >= 1, "{r}");
    let answered: u64 = value(&c.stdout, "answered").unwrap().parse().unwrap();
    assert!(answered >= 150, "{}", c.stdout);
}

/// A controller learns that the server died from the telemetry's heartbeat: it stays alive
/// while the server waits in lockstep for a second controller that never comes (no state for
/// seconds), and after the server is SIGKILLed the controller sees it gone with the heartbeat
/// still for less than a second.
#[test]
fn killed_server_noticed_by_heartbeat_within_a_second() {
    let sc = Scope::new("heartbeat");
    let server = sc.spawn(
        "server",
        &[(
            "AEROPLANT_TEST_SERVER_TOML",
            "mode = \"lockstep\"\nduration_s = 10.0\n[server.controllers]\nlockstep_expected = 2\nlockstep_timeout_s = 60.0"
                .into(),
        )],
    );
    let ctl = sc.spawn("watch", &[]);
    wait_for_file(&sc, "alive", 30.0);
    kill9(server);
    let c = wait(ctl, 30.0, "watching controller");
    assert_eq!(c.code, Some(0), "{}{}", c.stdout, c.stderr);
    assert_eq!(value(&c.stdout, "alive_marked").as_deref(), Some("1"));
    let silent: f64 = value(&c.stdout, "gone_silent_s").unwrap().parse().unwrap();
    assert!(silent < 1.0, "noticed after {silent} s");
}
