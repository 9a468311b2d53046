"""Structural checks of deploy/: the compose file and the Kubernetes manifests
parse, and their names, ports, environment variables and commands agree with
each other and with the btf binary's own flags (its --help output).

usage: check_deploy.py <repo root> <btf binary>
"""
import re
import subprocess
import sys
from pathlib import Path

import yaml

root, btf = Path(sys.argv[1]), sys.argv[2]
errors = []


def check(cond, msg):
    if not cond:
        errors.append(msg)


def help_of(*cmd):
    return subprocess.run([btf, *cmd, "--help"], capture_output=True, text=True, check=True).stdout


subcommands = set(re.findall(r"^  ([a-z-]+)\s", help_of(), re.M))
env_of = {c: set(re.findall(r"\[env: ([A-Z_]+)=", help_of(c))) for c in ("coordinator", "worker", "health")}
# Variables read by code rather than flags (token, object store).
extra_env = {"BTF_LOG", "AWS_ENDPOINT_URL", "AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_REGION", "AWS_ALLOW_HTTP"}


def port_of(addr):
    return int(addr.rsplit(":", 1)[1])


def check_command(argv, where):
    if argv[0].endswith("/btf"):
        argv = argv[1:]
    check(argv[0] in subcommands, f"{where}: {argv[0]!r} is not a btf subcommand")


# --- docker-compose -------------------------------------------------------
compose = yaml.safe_load((root / "deploy/docker-compose.yml").read_text())
svc = compose["services"]
check({"s3", "coordinator", "worker"} <= set(svc), "compose: services s3, coordinator, worker")
listen = port_of(svc["coordinator"]["environment"]["BTF_LISTEN"])
check(svc["coordinator"]["ports"][0].endswith(f":{listen}"), "compose: coordinator publishes its listen port")
host, port = svc["worker"]["environment"]["BTF_COORDINATOR"].split(":")
check(host == "coordinator" and int(port) == listen, "compose: workers reach the coordinator service's port")
for name in ("coordinator", "worker"):
    s = svc[name]
    check(s["image"] == "btf:local", f"compose: {name} runs btf:local")
    check_command(s["command"], f"compose {name} command")
    for var in s["environment"]:
        check(var in env_of[name] or var in extra_env or var == "BTF_TOKEN_FILE",
              f"compose {name}: {var} is not read by `btf {name}`")
    check(s["healthcheck"]["test"][0] == "CMD", f"compose {name}: exec-form health check (no shell in the image)")
    check_command(s["healthcheck"]["test"][1:], f"compose {name} health check")
    check("cluster_token" in s["secrets"], f"compose {name}: gets the token secret")
    check(s["environment"]["BTF_TOKEN_FILE"] == "/run/secrets/cluster_token", f"compose {name}: token file path")
    check(s["depends_on"][list(s["depends_on"])[0]]["condition"] == "service_healthy", f"compose {name}: waits for health")
check("BTF_TOKEN_FILE" in env_of["worker"] and "BTF_TOKEN_FILE" in env_of["coordinator"], "btf reads BTF_TOKEN_FILE")
s3_port = int(svc["s3"]["command"][svc["s3"]["command"].index("--port") + 1])
check(svc["coordinator"]["environment"]["AWS_ENDPOINT_URL"] == f"http://s3:{s3_port}", "compose: S3 endpoint matches the s3 service")
check("restart" in svc["worker"], "compose: workers have a restart policy")
# Issue 17: nothing published beyond the host's loopback, no default secret.
for name, s in svc.items():
    for p in s.get("ports", []):
        check(str(p).startswith("127.0.0.1:"), f"compose {name}: port {p} is published on every interface")
compose_text = (root / "deploy/docker-compose.yml").read_text()
check("change-me" not in compose_text and "BTF_S3_SECRET_KEY:?" in compose_text,
      "compose: the S3 secret has no default (compose refuses to start without one)")
check(svc["coordinator"]["environment"].get("BTF_ALLOW_PLAINTEXT_NETWORK") == "true",
      "compose: the coordinator on the private network says so explicitly")
check("BTF_ALLOW_STORES" in svc["worker"]["environment"], "compose: workers write only to the cluster's stores")

# --- Kubernetes -----------------------------------------------------------
docs = []
for f in sorted((root / "deploy/k8s").glob("*.yaml")):
    docs += [(f.name, d) for d in yaml.safe_load_all(f.read_text()) if d]
by_kind = {}
for f, d in docs:
    check({"apiVersion", "kind", "metadata"} <= set(d), f"{f}: apiVersion, kind, metadata")
    by_kind.setdefault(d["kind"], {})[d["metadata"]["name"]] = d
deps, svcs = by_kind.get("Deployment", {}), by_kind.get("Service", {})
check({"btf-coordinator", "btf-worker"} <= set(deps), "k8s: coordinator and worker Deployments")
coord = deps["btf-coordinator"]["spec"]["template"]["spec"]["containers"][0]
worker = deps["btf-worker"]["spec"]["template"]["spec"]["containers"][0]
cenv = {e["name"]: e.get("value") for e in coord["env"]}
wenv = {e["name"]: e.get("value") for e in worker["env"]}
kport = port_of(cenv["BTF_LISTEN"])
check(kport == listen, "k8s and compose listen on the same port")
check(coord["ports"][0]["containerPort"] == kport, "k8s: containerPort = BTF_LISTEN port")
service = svcs["btf-coordinator"]
check(service["spec"]["ports"][0]["port"] == kport, "k8s: Service port = coordinator port")
check(service["spec"]["selector"] == deps["btf-coordinator"]["spec"]["selector"]["matchLabels"], "k8s: Service selects the coordinator")
h, p = wenv["BTF_COORDINATOR"].split(":")
check(h == "btf-coordinator" and int(p) == kport, "k8s: workers reach the Service")
for name, c in (("coordinator", coord), ("worker", worker)):
    check(c["image"] == "btf:local", f"k8s {name}: same image as compose")
    check_command(c["args"], f"k8s {name} args")
    for var in (e["name"] for e in c["env"]):
        check(var in env_of[name] or var in extra_env, f"k8s {name}: {var} is not read by `btf {name}`")
    for probe in ("readinessProbe", "livenessProbe"):
        check_command(c[probe]["exec"]["command"], f"k8s {name} {probe}")
    check("requests" in c["resources"], f"k8s {name}: resource requests")
    refs = [r.get("configMapRef", r.get("secretRef"))["name"] for r in c["envFrom"]]
    check("btf-s3" in by_kind.get("ConfigMap", {}) and "btf-s3" in refs, f"k8s {name}: S3 ConfigMap")
    vols = deps[f"btf-{name}"]["spec"]["template"]["spec"]["volumes"]
    check(any(v.get("secret", {}).get("secretName") in by_kind.get("Secret", {}) for v in vols), f"k8s {name}: token Secret exists")
for cm in by_kind.get("ConfigMap", {}).values():
    for var in cm["data"]:
        check(var in extra_env or var in env_of["coordinator"], f"ConfigMap {var} is read by btf")

if errors:
    print("\n".join(errors))
    sys.exit(1)
print(f"deploy/ consistent: compose services {sorted(svc)}, k8s {sorted((k, n) for k, v in by_kind.items() for n in v)}")
