//! Every node config in `config/` loads into a real parameter server (as the launch files do with
//! `<rosparam file=... command="load"/>`): no YAML the ROS tools cannot store, such as `null`.

use std::time::Duration;

use vln_testkit::{repo_root, RosMaster};

#[test]
fn every_node_config_loads_with_rosparam() {
    let master = RosMaster::start().unwrap();
    let mut loaded = 0;
    for entry in std::fs::read_dir(repo_root().join("config")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("yaml") {
            continue;
        }
        let ns = format!("/{}", path.file_stem().unwrap().to_string_lossy());
        let out = master
            .run_tool("/usr/bin/rosparam", &["load", path.to_str().unwrap(), &ns], Duration::from_secs(30))
            .unwrap();
        assert!(out.status.success(), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
        loaded += 1;
    }
    assert!(loaded >= 1, "no config files found");
}
