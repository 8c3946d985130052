//! The files in deploy/ are valid for the programs that read them.

mod common;

use iceoryx2::prelude::*;

#[test]
fn the_deploy_iceoryx2_config_parses_with_iceoryx2() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/iceoryx2/iceoryx2.toml");
    let config = iceoryx2::config::Config::from_file(&FilePath::new(path.as_bytes()).unwrap())
        .expect("iceoryx2 should accept deploy/iceoryx2/iceoryx2.toml");
    assert_eq!(config.defaults.publish_subscribe.max_publishers, 20);
    assert_eq!(config.global.prefix.to_string(), "iox2_");
}

#[test]
fn the_systemd_unit_starts_the_coordinator_on_loopback() {
    let unit = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/systemd/praxis-coordinator.service")).unwrap();
    let exec = unit.lines().find(|l| l.starts_with("ExecStart=")).expect("an ExecStart line");
    assert!(exec.contains(" serve ") && exec.contains("--bind 127.0.0.1:"), "{exec}");
    // A token on loopback too: other users of the machine reach loopback.
    assert!(exec.contains("--require-token") && exec.contains("--token-file"), "{exec}");
    assert!(unit.lines().any(|l| l.starts_with("LoadCredential=token:")), "the token comes in as a systemd credential");
}

/// Runs `program args` and returns its stdout, failing with a clear message when it is
/// not installed (`.ci/run` installs kubernetes-validate; kubectl carries kustomize).
fn run_tool(program: &str, args: &[&str], install: &str) -> std::process::Output {
    match std::process::Command::new(program).args(args).output() {
        Ok(output) => output,
        Err(e) => panic!("{program} {args:?}: {e} ({install})"),
    }
}

/// Every object of `kubectl kustomize deploy/k8s`, as JSON (PyYAML reads the stream).
fn kustomized() -> (String, Vec<serde_json::Value>) {
    kustomized_at(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/k8s")))
}

/// Every object of `kubectl kustomize DIR`, as JSON.
fn kustomized_at(dir: &std::path::Path) -> (String, Vec<serde_json::Value>) {
    let base = dir.to_str().unwrap();
    let built = run_tool("kubectl", &["kustomize", base], "install kubectl >= 1.14, which has kustomize built in");
    assert!(built.status.success(), "kubectl kustomize {base}: {}", String::from_utf8_lossy(&built.stderr));
    let yaml = String::from_utf8(built.stdout).unwrap();
    static CALLS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let file = std::env::temp_dir().join(format!("praxis-kustomized-{}-{call}.yaml", std::process::id()));
    std::fs::write(&file, &yaml).unwrap();
    let json = common::OutputWithin::output_within(
        std::process::Command::new("python3")
            .args(["-c", "import json, sys, yaml; print(json.dumps(list(yaml.safe_load_all(open(sys.argv[1])))))"])
            .arg(&file),
        common::COMMAND_TIMEOUT,
    );
    let _ = std::fs::remove_file(&file);
    assert!(
        json.status.success(),
        "PyYAML (a dependency of kubernetes-validate) could not read the kustomize output: {}",
        String::from_utf8_lossy(&json.stderr)
    );
    (yaml, serde_json::from_slice(&json.stdout).unwrap())
}

fn object<'a>(objects: &'a [serde_json::Value], kind: &str, name_prefix: &str) -> &'a serde_json::Value {
    objects
        .iter()
        .find(|o| o["kind"] == kind && o["metadata"]["name"].as_str().is_some_and(|n| n.starts_with(name_prefix)))
        .unwrap_or_else(|| panic!("deploy/k8s has no {kind} {name_prefix}*"))
}

#[test]
fn the_kustomize_base_builds_and_validates_against_the_kubernetes_schemas() {
    let (yaml, objects) = kustomized();
    let file = std::env::temp_dir().join(format!("praxis-k8s-{}.yaml", std::process::id()));
    std::fs::write(&file, &yaml).unwrap();
    // Offline: kubernetes-validate carries the schemas of every Kubernetes release.
    let validated = run_tool(
        "kubernetes-validate",
        &["--strict", "--kubernetes-version", "1.32.0", "--quiet", file.to_str().unwrap()],
        "pip install kubernetes-validate",
    );
    let _ = std::fs::remove_file(&file);
    assert!(
        validated.status.success(),
        "kubernetes-validate refused deploy/k8s: {}{}",
        String::from_utf8_lossy(&validated.stdout),
        String::from_utf8_lossy(&validated.stderr)
    );
    let kinds: Vec<&str> = objects.iter().filter_map(|o| o["kind"].as_str()).collect();
    for kind in ["Namespace", "StatefulSet", "Service", "Deployment", "ConfigMap", "Secret"] {
        assert!(kinds.contains(&kind), "deploy/k8s lacks a {kind}: {kinds:?}");
    }
}

#[test]
fn the_kubernetes_base_runs_one_coordinator_behind_a_headless_service_with_hosts_on_memory_shm() {
    let (_, objects) = kustomized();
    let service = object(&objects, "Service", "praxis-coordinator");
    assert_eq!(service["spec"]["clusterIP"], "None", "the coordinator's Service is headless");
    let coordinator = object(&objects, "StatefulSet", "praxis-coordinator");
    assert_eq!(coordinator["spec"]["replicas"], 1);
    assert_eq!(coordinator["spec"]["serviceName"], service["metadata"]["name"]);
    assert!(coordinator["spec"]["volumeClaimTemplates"][0]["spec"]["resources"]["requests"]["storage"].is_string(), "a volume for runs");
    let hosts = object(&objects, "Deployment", "praxis-actor-host");
    let secret = object(&objects, "Secret", "praxis-token")["metadata"]["name"].as_str().unwrap();
    let spec = object(&objects, "ConfigMap", "praxis-spec")["metadata"]["name"].as_str().unwrap();
    for (what, pod) in [("coordinator", &coordinator["spec"]["template"]["spec"]), ("actor host", &hosts["spec"]["template"]["spec"])] {
        assert_eq!(pod["securityContext"]["runAsNonRoot"], true, "{what} runs as non-root");
        let container = &pod["containers"][0];
        let shm = container["volumeMounts"].as_array().unwrap().iter().find(|m| m["mountPath"] == "/dev/shm").expect("/dev/shm mounted");
        let volume = pod["volumes"].as_array().unwrap().iter().find(|v| v["name"] == shm["name"]).unwrap();
        assert_eq!(volume["emptyDir"]["medium"], "Memory", "{what}'s /dev/shm is in memory (iceoryx2)");
        // The token comes from the generated Secret (kustomize renamed every reference).
        let token_env = container["env"].as_array().unwrap().iter().find(|e| e["name"] == "PRAXIS_TOKEN").expect("PRAXIS_TOKEN");
        assert_eq!(token_env["valueFrom"]["secretKeyRef"]["name"], secret, "{what}'s token");
        assert_eq!(pod["automountServiceAccountToken"], false, "{what} mounts no service-account token");
        for (kind, resource) in [("requests", "cpu"), ("limits", "cpu"), ("requests", "ephemeral-storage"), ("limits", "ephemeral-storage")]
        {
            assert!(container["resources"][kind][resource].is_string(), "{what} has {kind}.{resource}");
        }
    }
    // Hosts hold the fleet's host credential, never the admin token.
    let host_env = hosts["spec"]["template"]["spec"]["containers"][0]["env"].as_array().unwrap();
    let host_token = host_env.iter().find(|e| e["name"] == "PRAXIS_TOKEN").unwrap();
    assert_eq!(host_token["valueFrom"]["secretKeyRef"]["key"], "host-token");
    // Only the hosts and labelled clients reach the coordinator's port; nothing reaches a host.
    let policy = object(&objects, "NetworkPolicy", "praxis-coordinator");
    assert_eq!(policy["spec"]["podSelector"]["matchLabels"]["app.kubernetes.io/name"], "praxis-coordinator");
    let from = &policy["spec"]["ingress"][0]["from"];
    assert_eq!(from[0]["podSelector"]["matchLabels"]["app.kubernetes.io/name"], "praxis-actor-host");
    let host_policy = object(&objects, "NetworkPolicy", "praxis-actor-host");
    assert_eq!(host_policy["spec"]["ingress"], serde_json::json!([]));
    let container = &coordinator["spec"]["template"]["spec"]["containers"][0];
    let port = container["ports"][0]["containerPort"].clone();
    let args: Vec<&str> = container["args"].as_array().unwrap().iter().filter_map(|a| a.as_str()).collect();
    assert!(args.starts_with(&["serve"]) && args.contains(&"--token-file"), "{args:?}");
    assert!(args.contains(&"--require-token") && args.contains(&"--host-credentials"), "{args:?}");
    let volumes = coordinator["spec"]["template"]["spec"]["volumes"].as_array().unwrap();
    assert!(volumes.iter().any(|v| v["configMap"]["name"] == spec), "the spec is mounted from its ConfigMap");
    let host_args: Vec<&str> =
        hosts["spec"]["template"]["spec"]["containers"][0]["args"].as_array().unwrap().iter().filter_map(|a| a.as_str()).collect();
    let dial = host_args[host_args.iter().position(|a| *a == "--coordinator").unwrap() + 1];
    let service_name = service["metadata"]["name"].as_str().unwrap();
    assert!(dial.contains(&format!("praxis-coordinator-0.{service_name}:{port}")), "hosts dial the StatefulSet's pod: {dial}");
}

/// TLS end to end: the coordinator serves its gRPC port with the certificate of the TLS
/// Secret, the hosts dial https and verify it with the Secret's CA (and hold nothing else
/// of it), and the probes, which speak no TLS, ask the plaintext health-only port.
#[test]
fn the_kubernetes_base_speaks_tls_end_to_end() {
    let (_, objects) = kustomized();
    let tls = object(&objects, "Secret", "praxis-tls");
    let tls_name = tls["metadata"]["name"].as_str().unwrap();
    for key in ["tls.crt", "tls.key", "ca.crt"] {
        assert!(tls["data"][key].is_string(), "the TLS Secret has {key}");
    }
    let strings = |value: &serde_json::Value| -> Vec<String> {
        value.as_array().unwrap().iter().filter_map(|a| a.as_str().map(String::from)).collect()
    };
    let after =
        |args: &[String], flag: &str| args[args.iter().position(|a| a == flag).unwrap_or_else(|| panic!("{flag} in {args:?}")) + 1].clone();
    let coordinator = &object(&objects, "StatefulSet", "praxis-coordinator")["spec"]["template"]["spec"];
    let container = &coordinator["containers"][0];
    let args = strings(&container["args"]);
    let mount = |pod: &serde_json::Value, path: &str| {
        let mount = pod["containers"][0]["volumeMounts"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| path.starts_with(m["mountPath"].as_str().unwrap()))
            .cloned();
        let mount = mount.unwrap_or_else(|| panic!("{path} is mounted"));
        pod["volumes"].as_array().unwrap().iter().find(|v| v["name"] == mount["name"]).unwrap().clone()
    };
    for flag in ["--tls-cert", "--tls-key"] {
        assert_eq!(mount(coordinator, &after(&args, flag))["secret"]["secretName"], tls_name, "{flag} is of the TLS Secret");
    }
    let health = after(&args, "--health-bind");
    let health_port: u64 = health.rsplit(':').next().unwrap().parse().unwrap();
    let grpc_port = container["ports"][0]["containerPort"].as_u64().unwrap();
    assert_ne!(health_port, grpc_port, "health alone is on a port of its own");
    for probe in ["startupProbe", "readinessProbe", "livenessProbe"] {
        assert_eq!(container[probe]["grpc"]["port"].as_u64(), Some(health_port), "the coordinator's {probe} asks the health-only port");
    }
    let hosts = &object(&objects, "Deployment", "praxis-actor-host")["spec"]["template"]["spec"];
    let host_args = strings(&hosts["containers"][0]["args"]);
    assert!(after(&host_args, "--coordinator").starts_with("https://"), "{host_args:?}");
    let ca = mount(hosts, &after(&host_args, "--tls-ca"));
    assert_eq!(ca["secret"]["secretName"], tls_name);
    assert_eq!(ca["secret"]["items"], serde_json::json!([{ "key": "ca.crt", "path": "ca.crt" }]), "a host holds the CA alone");
}

#[test]
fn the_container_image_is_multi_stage_and_runs_the_binary_as_non_root() {
    let dockerfile = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/container/Dockerfile")).unwrap();
    let stages: Vec<&str> = dockerfile.lines().filter(|l| l.starts_with("FROM ")).collect();
    assert_eq!(stages.len(), 2, "a build stage and a runtime stage: {stages:?}");
    let runtime = dockerfile.split(stages[1]).nth(1).unwrap();
    let copies: Vec<&str> = runtime.lines().filter(|l| l.starts_with("COPY")).collect();
    assert_eq!(copies, ["COPY --from=build /out/praxis /usr/local/bin/praxis"], "the runtime stage gets the binary only");
    let user = runtime.lines().find(|l| l.starts_with("USER ")).expect("a USER line");
    assert!(!user.contains("root") && !user.contains(" 0"), "{user}");
}

/// The example overlay builds on the base once its secret files exist, pins the image by
/// digest and replaces the placeholder secrets (the tokens and the TLS files).
#[test]
fn the_example_overlay_pins_the_image_by_digest_and_replaces_the_secret() {
    let copy = std::env::temp_dir().join(format!("praxis-overlay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&copy);
    let deploy = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy"));
    for folder in ["k8s", "k8s-overlay-example"] {
        std::fs::create_dir_all(copy.join(folder)).unwrap();
        for entry in std::fs::read_dir(deploy.join(folder)).unwrap().flatten() {
            std::fs::copy(entry.path(), copy.join(folder).join(entry.file_name())).unwrap();
        }
    }
    for (file, text) in [
        ("token.txt", "admin-token-of-my-own-0123"),
        ("host-token.txt", "host-token-of-my-own-0123"),
        ("hosts.txt", "* host-token-of-my-own-0123"),
        ("tls.crt", "-----BEGIN CERTIFICATE-----"),
        ("tls.key", "-----BEGIN PRIVATE KEY-----"),
        ("ca.crt", "-----BEGIN CERTIFICATE-----"),
    ] {
        std::fs::write(copy.join("k8s-overlay-example").join(file), text).unwrap();
    }
    let (yaml, objects) = kustomized_at(&copy.join("k8s-overlay-example"));
    std::fs::remove_dir_all(&copy).unwrap();
    assert!(!yaml.contains("change-me"), "the placeholders are replaced");
    let coordinator = object(&objects, "StatefulSet", "praxis-coordinator");
    let image = coordinator["spec"]["template"]["spec"]["containers"][0]["image"].as_str().unwrap();
    assert!(image.contains("@sha256:"), "pinned by digest: {image}");
}
