"""Check deploy/kubernetes/test-job.yaml: it parses, and its parts agree with each other.

Usage: python3 check_kubernetes.py MANIFEST

Checks that the test Job is an Indexed Job whose `--shard-count` equals its `completions`,
retried per index (with the restart policy that needs), that its policy address names the
Service and port of the policy server, that the Service selects the Deployment, which asks
for one GPU, that both Jobs mount the volume the claim declares, that the report Job is
created suspended, and that the shell scripts of the containers parse (`sh -n`).
Prints a JSON summary on stdout for the Rust test.

Exit codes: 0 passed, 1 a check failed (AssertionError), 3 a module is missing.
"""

import json
import re
import subprocess
import sys

try:
    import yaml
except ImportError as e:  # the Rust test skips on this code unless Python is required
    print(f"missing Python module: {e}", file=sys.stderr)
    sys.exit(3)


def main(path):
    with open(path, encoding="utf-8") as f:
        docs = [d for d in yaml.safe_load_all(f) if d is not None]
    by = {(d["kind"], d["metadata"]["name"]): d for d in docs}
    assert len(by) == len(docs), "two objects of one kind and name"

    claims = {name for kind, name in by if kind == "PersistentVolumeClaim"}
    assert len(claims) == 1, f"one volume claim, not {claims}"
    claim = next(iter(claims))
    assert "ReadWriteMany" in by[("PersistentVolumeClaim", claim)]["spec"]["accessModes"]

    test = by[("Job", "vlamotor-test")]["spec"]
    assert test["completionMode"] == "Indexed"
    assert test.get("backoffLimitPerIndex", 0) > 0 or test.get("backoffLimit", 0) > 0
    pod = test["template"]["spec"]
    if "backoffLimitPerIndex" in test:
        assert pod["restartPolicy"] == "Never", "backoffLimitPerIndex needs restartPolicy Never"
    assert 1 <= test["parallelism"] <= test["completions"]
    script = pod["containers"][0]["command"][-1]
    flags = " ".join(script.split())
    assert "vlamotor test /data/pool " in flags and " -o /data/runs " in flags, script
    assert " --shard auto " in flags, script
    count = re.search(r"--shard-count (\d+)", flags)
    assert count, "no --shard-count in the test command"
    assert int(count.group(1)) == test["completions"], (
        f"--shard-count {count.group(1)} but completions {test['completions']}"
    )

    address = re.search(r"--policy (\S+)", flags).group(1)
    served = re.fullmatch(r"(?:openpi://|openvla\+https?://)([^:/]+):(\d+)(?:/\S*)?", address)
    assert served, f"`{address}` is not a policy server's address"
    host, port = served.groups()
    service = by[("Service", host)]["spec"]
    assert int(port) in [p["port"] for p in service["ports"]], f"{host} has no port {port}"
    server = by[("Deployment", host)]["spec"]
    assert server["selector"]["matchLabels"] == service["selector"]
    labels = server["template"]["metadata"]["labels"]
    assert all(labels.get(k) == v for k, v in service["selector"].items())
    limits = server["template"]["spec"]["containers"][0]["resources"]["limits"]
    assert limits["nvidia.com/gpu"] == 1

    report = by[("Job", "vlamotor-report")]["spec"]
    assert report["suspend"] is True, "the report must wait, suspended, for the test Job"

    scripts = 0
    for job in (test, report):
        spec = job["template"]["spec"]
        assert [v["persistentVolumeClaim"]["claimName"] for v in spec["volumes"]] == [claim]
        for c in spec.get("initContainers", []) + spec["containers"]:
            if c["command"][:2] == ["sh", "-c"]:
                subprocess.run(["sh", "-n", "-c", c["command"][2]], check=True)
                scripts += 1
        assert spec["containers"][0]["volumeMounts"][0]["mountPath"] == "/data"

    print(json.dumps({
        "objects": sorted(f"{k}/{n}" for k, n in by),
        "shards": test["completions"],
        "policy": address,
        "scripts": scripts,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
