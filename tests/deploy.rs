//! deploy/ cannot be applied here (no Kubernetes); it is validated
//! structurally instead: the compose file and the manifests parse, and
//! their names, ports, variables and commands agree with each other and
//! with the binary's flags. (The compose cluster itself runs in CI:
//! deploy/compose-test.sh.)

mod common;

#[test]
fn compose_and_kubernetes_files_agree_with_the_binary() {
    let root = common::repo_root();
    let out = common::run_python("check_deploy.py", &[root.to_str().unwrap(), env!("CARGO_BIN_EXE_btf")]);
    assert!(out.contains("deploy/ consistent"), "{out}");
}
