//! The image and the five-container graph (tools/docker-graph): built with podman from the local
//! Debian base and the binary under test, one container per node (podman run where the engine
//! may start containers, else buildah with chroot isolation), the upright catch seen in the
//! supervisor container's log and from the host's `pendubot topic echo`.
//!
//! Runs only where the engine and the base are there: root, podman and buildah installed
//! (Debian: apt-get install podman buildah debootstrap) and the image
//! localhost/debian-local:bookworm made (tools/docker-graph makes it with debootstrap, which
//! needs a Debian mirror; this test never downloads). Otherwise it says SKIPPED and why.

mod common;
use common::*;
use std::process::Command;

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn image_builds_and_the_five_container_graph_catches_the_arm() {
    let root = unsafe { libc_geteuid() } == 0;
    if !root || !have("podman") || !have("buildah") {
        println!("SKIPPED the container graph: needs root with podman and buildah (apt-get install podman buildah debootstrap)");
        return;
    }
    let base = Command::new("podman")
        .args([
            "--storage-driver",
            "vfs",
            "image",
            "exists",
            "localhost/debian-local:bookworm",
        ])
        .status()
        .is_ok_and(|s| s.success());
    if !base {
        println!("SKIPPED the container graph: no base image localhost/debian-local:bookworm (run tools/docker-graph once: it makes it with debootstrap)");
        return;
    }
    let out = Command::new(repo_root().join("tools/docker-graph"))
        .current_dir(repo_root())
        .env("PENDUBOT_EXE", env!("CARGO_BIN_EXE_pendubot"))
        .env("NO_DEBOOTSTRAP", "1")
        .output()
        .unwrap();
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("Successfully tagged localhost/pendubot:latest"),
        "{text}"
    );
    assert!(text.contains("docker-graph: plant=0"), "{text}");
    assert!(
        text.contains(
            "q:  2 -> -3  throw_up      -> catch_upright (rule 4: W_u < c_u: catch at upright)"
        ),
        "{text}"
    );
    assert!(text.contains("docker-graph: OK"), "{text}");
    // The containers ran the offline run's trajectory (lockstep equals offline).
    let (v, _) = pendubot_json(&["sim", "--json", "--no-output"]);
    let fin = v["final_state"].as_array().unwrap();
    let line = text
        .lines()
        .find(|l| l.contains("plant: final true state"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.contains(&format!("[{}, ", fin[0].as_f64().unwrap())),
        "{line} vs {fin:?}"
    );
}

unsafe extern "C" {
    #[link_name = "geteuid"]
    fn libc_geteuid() -> u32;
}
