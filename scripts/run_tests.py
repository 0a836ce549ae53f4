#!/usr/bin/env python3
"""Runs the workspace's test binaries, already built by `cargo test --workspace --no-run`, in two
lanes at once: vln_cli's binaries (the over-ROS evaluations, which mostly wait on the simulated
robot in real time) beside every other package's. Within a lane the binaries run one after the
other and each runs its tests as `cargo test` would (same harness, threads, working directory and
CARGO_* variables), so a test sees what it sees under `cargo test`.

Why not two `cargo test -p` runs: cargo unifies features over the packages it is given, so a
per-package run rebuilds shared crates (and the node executables the ROS tests launch) while the
other run is using them.

Usage: run_tests.py CARGO_JSON [test binary args...]
  CARGO_JSON: the output of `cargo test --workspace --no-run --message-format=json`.
Prints the rest lane as it runs, then the vln_cli lane; exits non-zero if any binary failed.
"""

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

# The lane that runs beside the rest (package name).
SIDE_LANE_PACKAGE = "vln_cli"


def test_binaries(cargo_json: Path, repo: Path):
    """(package, manifest dir, source path, executable) of each test harness artifact, in build
    order, each once."""
    metadata = json.loads(
        subprocess.run(
            ["cargo", "metadata", "--no-deps", "--format-version", "1", "--locked"],
            cwd=repo, check=True, capture_output=True, text=True,
        ).stdout
    )
    packages = {p["id"]: p for p in metadata["packages"]}
    seen = set()
    binaries = []
    for line in cargo_json.read_text().splitlines():
        if not line.startswith("{"):
            continue
        message = json.loads(line)
        if message.get("reason") != "compiler-artifact" or not message["profile"]["test"]:
            continue
        executable = message.get("executable")
        if not executable or executable in seen:
            continue
        seen.add(executable)
        package = packages[message["package_id"]]
        binaries.append((package, message["target"], executable))
    return binaries


def run_lane(binaries, args, out, failures, repo: Path):
    for package, target, executable in binaries:
        manifest_dir = Path(package["manifest_path"]).parent
        kind = "unittests " if target["kind"] != ["test"] else ""
        source = os.path.relpath(target["src_path"], manifest_dir)
        out.write(f"     Running {kind}{source} ({os.path.relpath(executable, repo)})\n")
        out.flush()
        env = dict(os.environ)
        version = package["version"].split(".")
        env.update({
            "CARGO_MANIFEST_DIR": str(manifest_dir),
            "CARGO_MANIFEST_PATH": package["manifest_path"],
            "CARGO_PKG_NAME": package["name"],
            "CARGO_PKG_VERSION": package["version"],
            "CARGO_PKG_VERSION_MAJOR": version[0],
            "CARGO_PKG_VERSION_MINOR": version[1],
            "CARGO_PKG_VERSION_PATCH": version[2].split("-")[0],
            "CARGO_CRATE_NAME": target["name"].replace("-", "_"),
        })
        status = subprocess.run(
            [executable, *args], cwd=manifest_dir, env=env, stdout=out, stderr=subprocess.STDOUT,
        ).returncode
        if status != 0:
            failures.append(f"{package['name']} {source}: exit status {status}")
        out.flush()


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    repo = Path(__file__).resolve().parent.parent
    binaries = test_binaries(Path(sys.argv[1]), repo)
    args = sys.argv[2:]
    side = [b for b in binaries if b[0]["name"] == SIDE_LANE_PACKAGE]
    rest = [b for b in binaries if b[0]["name"] != SIDE_LANE_PACKAGE]
    failures = []
    side_log = repo / "target" / "test-output-side-lane.txt"
    with open(side_log, "w") as side_out:
        side_thread = threading.Thread(target=run_lane, args=(side, args, side_out, failures, repo))
        side_thread.start()
        run_lane(rest, args, sys.stdout, failures, repo)
        side_thread.join()
    sys.stdout.write(side_log.read_text())
    for failure in failures:
        print(f"[test] failed: {failure}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
