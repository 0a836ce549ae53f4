//! A panic on a node's callback thread ends the whole process (so roslaunch respawns it) instead of
//! leaving a poisoned lock and a node that stays up doing nothing. The test runs itself as a child
//! process that installs the hook and panics on a thread while holding a lock.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::sync::{Arc, Mutex};

const CHILD: &str = "VLN_PANIC_CHILD";

#[test]
fn a_panic_on_any_thread_ends_the_process() {
    if std::env::var_os(CHILD).is_some() {
        vln_ros::init_logging("info");
        vln_ros::abort_on_panic();
        let state = Arc::new(Mutex::new(0u32));
        let s = Arc::clone(&state);
        let _ = std::thread::spawn(move || {
            let _guard = s.lock().unwrap();
            panic!("a callback failed");
        })
        .join();
        // Without the hook the main thread goes on with a poisoned lock.
        println!("still running, lock poisoned: {}", state.lock().is_err());
        std::process::exit(0);
    }
    let exe = std::env::current_exe().unwrap();
    let out = Command::new(exe)
        .args(["--exact", "a_panic_on_any_thread_ends_the_process", "--nocapture"])
        .env(CHILD, "1")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        out.status.signal(),
        Some(6),
        "the child was not aborted: {:?}\n{stdout}\n{stderr}",
        out.status
    );
    assert!(!stdout.contains("still running"), "{stdout}");
    assert!(stderr.contains("panic: the node stops") && stderr.contains("a callback failed"), "{stderr}");
}
