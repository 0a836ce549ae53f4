//! The `vln_parser` node on a private roscore: an instruction on /vln/instruction gives a latched
//! /vln/plan that Debian's rostopic decodes; an LLM backend that cannot be reached falls back to the
//! rules and says so in ~status; a bad instruction is refused and the node keeps running.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::io::Write;
use std::time::Duration;

use vln_testkit::RosMaster;

const NODE: &str = env!("CARGO_BIN_EXE_vln_parser");
const LONG: Duration = Duration::from_secs(30);

fn load_params(master: &RosMaster, yaml: &str) {
    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(yaml.as_bytes()).unwrap();
    let path = file.path().to_str().unwrap().to_owned();
    let out = master.run_tool("/usr/bin/rosparam", &["load", &path, "/vln_parser"], LONG).unwrap();
    assert!(out.status.success(), "rosparam load: {}", String::from_utf8_lossy(&out.stderr));
}

fn wait_for_service(master: &RosMaster, name: &str) {
    let found = vln_testkit::wait_for(LONG, || {
        let out = master.run_tool("/usr/bin/rosservice", &["list"], LONG).ok()?;
        String::from_utf8_lossy(&out.stdout).contains(name).then_some(())
    });
    assert!(found.is_some(), "service {name} never appeared");
}

fn publish_instruction(master: &RosMaster, text: &str) {
    let data = format!("data: '{text}'");
    let out = master
        .run_tool("/usr/bin/rostopic", &["pub", "-1", "/vln/instruction", "std_msgs/String", &data], LONG)
        .unwrap();
    assert!(out.status.success(), "rostopic pub: {}", String::from_utf8_lossy(&out.stderr));
}

fn echo(master: &RosMaster, topic: &str) -> String {
    let out = master.run_tool("/usr/bin/rostopic", &["echo", "-n", "1", topic], LONG).unwrap();
    assert!(out.status.success(), "rostopic echo {topic}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn parser_node_publishes_plans_falls_back_and_survives_bad_input() {
    let master = RosMaster::start().unwrap();
    // The LLM backend pointed at a port where nothing listens: every call fails at once.
    let dead_port = vln_testkit::free_port().unwrap();
    load_params(
        &master,
        &format!(
            "backend: openai\nfallback_to_rules: true\nllm:\n  base_url: http://127.0.0.1:{dead_port}/v1\n  max_retries: 0\n  connect_timeout_s: 1.0\n"
        ),
    );
    let mut node = master.spawn(NODE, &[]).unwrap();
    wait_for_service(&master, "/vln_parser/parse");

    publish_instruction(&master, "Go to the left side of the green chair, then turn right by 45 degrees.");
    let plan = echo(&master, "/vln/plan");
    assert!(plan.contains("name: \"move_to_left\""), "{plan}");
    assert!(plan.contains("landmark: \"green chair\""), "{plan}");
    assert!(plan.contains("name: \"turn_right\""), "{plan}");
    assert!(plan.contains("angle_deg: 45.0"), "{plan}");
    assert!(plan.contains("backend: \"rules\""), "{plan}");
    let status = echo(&master, "/vln_parser/status");
    assert!(status.contains("fallback"), "status does not say it fell back: {status}");

    // Nonsense is refused with a reason, and the node keeps serving.
    publish_instruction(&master, "qwerty zxcv");
    let refused = vln_testkit::wait_for(LONG, || {
        let s = echo(&master, "/vln_parser/status");
        s.contains("refused").then_some(s)
    });
    assert!(refused.is_some(), "the bad instruction was not reported as refused");
    assert!(node.is_running(), "the node died on a bad instruction");
    let out = master
        .run_tool("/usr/bin/rosservice", &["call", "/vln_parser/parse", "instruction: 'turn around'"], LONG)
        .unwrap();
    let reply = String::from_utf8_lossy(&out.stdout);
    assert!(reply.contains("success: True"), "{reply} {}", String::from_utf8_lossy(&out.stderr));
    assert!(reply.contains("angle_deg: 180.0"), "{reply}");

    let out = node.interrupt(Duration::from_secs(10)).unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        log.contains("instruction refused"),
        "the refusal is not logged (status {:?}): stderr {log} stdout {}",
        out.status,
        String::from_utf8_lossy(&out.stdout)
    );
}
