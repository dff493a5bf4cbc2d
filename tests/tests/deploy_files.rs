//! The deployment files in `docker/` (issue 21), checked as far as no container engine runs here:
//! the YAML parses, the Slurm script passes `bash -n`, every `overtop` command line they hold is
//! accepted by the real binary's parser, every `OVERTOP_*` / pod variable they set is one the
//! binary reads, the probes' paths answer 200 on a real server, and the image runs unprivileged
//! with a health check.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use overtop_e2e::{Server, overtop, overtop_binary, scratch};
use serde_yaml::Value;

fn docker(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docker")
        .join(name)
}

fn yaml_documents(path: &Path) -> Vec<Value> {
    use serde::Deserialize;
    let text = std::fs::read_to_string(path).unwrap();
    serde_yaml::Deserializer::from_str(&text)
        .map(|doc| Value::deserialize(doc).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect()
}

fn strings(v: &Value) -> Vec<String> {
    v.as_sequence()
        .unwrap_or_else(|| panic!("a list of strings: {v:?}"))
        .iter()
        .map(|s| s.as_str().expect("a string").to_string())
        .collect()
}

/// `overtop ARGS --help` must succeed (clap refuses an unknown flag before it reaches the
/// `--help`), and each `--flag` of ARGS must be listed in that help.
fn check_command(args: &[String], origin: &str) {
    assert!(!args.is_empty(), "{origin}: an empty command");
    let out = overtop().args(args).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{origin}: `overtop {}` is refused: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    for flag in args.iter().filter(|a| a.starts_with("--")) {
        let flag = flag.split('=').next().unwrap();
        assert!(
            help.contains(&format!("{flag} ")) || help.contains(&format!("{flag}\n")),
            "{origin}: `{flag}` is not an option of `overtop {}`",
            args[0]
        );
    }
}

/// Every name must occur in the binary (the names it reads are string constants in it).
fn check_variables(names: &BTreeSet<String>, origin: &str) {
    let binary = std::fs::read(overtop_binary()).unwrap();
    for name in names {
        assert!(
            binary.windows(name.len()).any(|w| w == name.as_bytes()),
            "{origin}: the binary reads no variable `{name}`"
        );
    }
}

fn ours(name: &str) -> bool {
    name.starts_with("OVERTOP_") || name.starts_with("POD_")
}

#[test]
fn compose_file_parses_and_its_commands_and_variables_exist() {
    let path = docker("compose.yaml");
    let docs = yaml_documents(&path);
    let services = docs[0]["services"].as_mapping().expect("services");
    assert!(services.contains_key("api") && services.contains_key("worker"));
    let mut variables = BTreeSet::new();
    for (name, service) in services {
        let name = name.as_str().unwrap();
        let origin = format!("compose.yaml service {name}");
        check_command(&strings(&service["command"]), &origin);
        if let Some(env) = service["environment"].as_mapping() {
            for key in env.keys() {
                let key = key.as_str().unwrap();
                assert!(ours(key), "{origin}: unexpected variable {key}");
                variables.insert(key.to_string());
            }
        }
        // No fixed container name: workers scale with `--scale worker=N`.
        assert!(service.get("container_name").is_none(), "{origin}");
    }
    check_variables(&variables, "compose.yaml");
    let api = &services["api"];
    let test = strings(&api["healthcheck"]["test"]);
    assert_eq!(&test[..2], ["CMD", "overtop"]);
    check_command(&test[2..], "compose.yaml api healthcheck");
    assert!(test.last().unwrap().ends_with("/readyz"));
    assert_eq!(
        services["worker"]["depends_on"]["api"]["condition"].as_str(),
        Some("service_healthy")
    );
    assert!(
        strings(&api["volumes"])
            .iter()
            .any(|v| v.ends_with(":/data")),
        "the database lives on a volume"
    );
}

#[test]
fn kubernetes_files_parse_with_one_api_replica_and_existing_commands() {
    let mut kinds = Vec::new();
    let mut probes = BTreeSet::new();
    for file in ["k8s/api.yaml", "k8s/workers.yaml"] {
        let mut variables = BTreeSet::new();
        for doc in yaml_documents(&docker(file)) {
            let kind = doc["kind"].as_str().expect("kind").to_string();
            let name = doc["metadata"]["name"].as_str().unwrap().to_string();
            if kind == "Deployment" {
                let spec = &doc["spec"];
                let pod = &spec["template"]["spec"];
                assert_eq!(
                    pod["securityContext"]["runAsNonRoot"].as_bool(),
                    Some(true),
                    "{file} {name}"
                );
                if name == "overtop-api" {
                    assert_eq!(spec["replicas"].as_u64(), Some(1), "one SQLite writer");
                    assert_eq!(spec["strategy"]["type"].as_str(), Some("Recreate"));
                }
                for c in pod["containers"].as_sequence().unwrap() {
                    check_command(&strings(&c["args"]), &format!("{file} {name}"));
                    for e in c["env"].as_sequence().into_iter().flatten() {
                        let key = e["name"].as_str().unwrap();
                        assert!(ours(key), "{file}: unexpected variable {key}");
                        variables.insert(key.to_string());
                    }
                    for probe in ["readinessProbe", "livenessProbe"] {
                        if let Some(p) = c[probe]["httpGet"]["path"].as_str() {
                            probes.insert(p.to_string());
                        }
                    }
                }
            }
            kinds.push((kind, name));
        }
        check_variables(&variables, file);
    }
    for wanted in [
        ("PersistentVolumeClaim", "overtop-data"),
        ("Deployment", "overtop-api"),
        ("Service", "overtop-api"),
        ("Deployment", "overtop-worker"),
    ] {
        assert!(
            kinds
                .iter()
                .any(|(k, n)| (k.as_str(), n.as_str()) == wanted),
            "{wanted:?} in {kinds:?}"
        );
    }
    // The probes' paths answer on a real server, and so does `overtop probe` (the image's
    // health check).
    assert_eq!(
        probes,
        BTreeSet::from(["/healthz".to_string(), "/readyz".to_string()])
    );
    let dir = scratch("deploy-probes");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    for path in &probes {
        let (status, body) = overtop_e2e::http(&server.addr, "GET", path, None).unwrap();
        assert_eq!(status, 200, "{path}: {body}");
        let out = overtop()
            .args(["probe", &format!("{}{path}", server.url)])
            .output()
            .unwrap();
        assert!(out.status.success(), "overtop probe {path}");
    }
    let out = overtop()
        .args(["probe", &format!("{}/nothing-here", server.url)])
        .output()
        .unwrap();
    assert!(!out.status.success(), "a 404 is not healthy");
}

#[test]
fn dockerfile_runs_unprivileged_with_a_health_check_the_binary_has() {
    let text = std::fs::read_to_string(docker("Dockerfile")).unwrap();
    // Instructions, with continuation lines joined.
    let joined = text.replace("\\\n", " ");
    let lines: Vec<&str> = joined
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect();
    assert!(
        lines.iter().filter(|l| l.starts_with("FROM ")).count() >= 2,
        "a multi-stage build"
    );
    let user = lines
        .iter()
        .rev()
        .find_map(|l| l.strip_prefix("USER "))
        .expect("a USER");
    assert!(
        !["root", "0", "0:0"].contains(&user.trim()),
        "runs as root: {user}"
    );
    let json_array = |l: &str| -> Vec<String> {
        let start = l.find('[').expect("exec form");
        serde_json::from_str(&l[start..]).expect("a JSON array")
    };
    let health = lines
        .iter()
        .find(|l| l.starts_with("HEALTHCHECK "))
        .expect("a HEALTHCHECK");
    let health = json_array(&health[health.find(" CMD ").expect("CMD")..]);
    assert_eq!(health[0], "overtop");
    check_command(&health[1..], "Dockerfile HEALTHCHECK");
    let cmd = lines
        .iter()
        .rev()
        .find(|l| l.starts_with("CMD "))
        .expect("a CMD");
    check_command(&json_array(cmd), "Dockerfile CMD");
    let variables: BTreeSet<String> = lines
        .iter()
        .filter_map(|l| l.strip_prefix("ENV "))
        .filter_map(|l| l.split('=').next())
        .map(|k| k.trim().to_string())
        .collect();
    check_variables(&variables, "Dockerfile");
    // The config it copies in is one the server reads.
    assert!(text.contains("COPY config/default.toml"));
}

#[test]
fn slurm_script_passes_bash_n_and_its_worker_flags_exist() {
    let path = docker("slurm-workers.sbatch");
    let status = std::process::Command::new("bash")
        .arg("-n")
        .arg(&path)
        .status()
        .unwrap();
    assert!(status.success(), "bash -n {}", path.display());
    let text = std::fs::read_to_string(&path).unwrap();
    let joined = text.replace("\\\n", " ");
    let line = joined
        .lines()
        .find(|l| l.trim_start().starts_with("srun"))
        .expect("an srun line");
    let words: Vec<&str> = line.split_whitespace().collect();
    let at = words.iter().position(|w| *w == "overtop").expect("overtop");
    // Shell words of the overtop command, with the variables' values replaced by a sample.
    let args: Vec<String> = words[at + 1..]
        .iter()
        .map(|w| {
            if w.contains('$') {
                "2".to_string()
            } else {
                w.to_string()
            }
        })
        .collect();
    check_command(&args, "slurm-workers.sbatch");
}
