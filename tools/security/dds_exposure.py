"""Who can reach this graph over DDS: one talker here, listeners on this host (same and another ROS_DOMAIN_ID)
and on a second host simulated by a network namespace (root only: `ip netns`), once per discovery range, and
whether the installed Fast DDS can enforce DDS security (SROS2). Prints one line per case; the README's security
table quotes it.

    sudo .venv/bin/python tools/security/dds_exposure.py      # after `source env.sh`
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

NAMESPACE, HOST_ADDRESS, PEER_ADDRESS = "poulbot_probe", "10.77.0.1/24", "10.77.0.2/24"
TALKER = textwrap.dedent("""
    import sys, time, rclpy
    from std_msgs.msg import String
    rclpy.init(); node = rclpy.create_node("exposure_talker")
    publisher = node.create_publisher(String, "exposure", 10)
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end:
        publisher.publish(String(data="hello")); rclpy.spin_once(node, timeout_sec=0.1)
""")
LISTENER = textwrap.dedent("""
    import sys, time, rclpy
    from std_msgs.msg import String
    rclpy.init(); node = rclpy.create_node("exposure_listener"); got = []
    node.create_subscription(String, "exposure", got.append, 10)
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end and not got:
        rclpy.spin_once(node, timeout_sec=0.1)
    print("reached" if got else "not reached")
""")
SECURE_NODE = textwrap.dedent("""
    import rclpy
    rclpy.init(args=["--ros-args", "--enclave", "/probe"])
    try:
        rclpy.create_node("secure_probe"); print("a secure participant was created")
    except Exception as error:
        print("refused:", " ".join(str(error).split()))
""")


def run(command, **kwargs):
    return subprocess.run(command, capture_output=True, text=True, **kwargs)


def environment(domain: int, discovery_range: str) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE=discovery_range)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)  # the project's profile is shared memory: test the wire
    return env


def make_peer_host() -> bool:
    if os.geteuid() != 0:
        return False
    run(["ip", "netns", "del", NAMESPACE])
    steps = [["ip", "netns", "add", NAMESPACE], ["ip", "link", "add", "poulbot_a", "type", "veth", "peer", "name",
                                                  "poulbot_b"],
             ["ip", "link", "set", "poulbot_b", "netns", NAMESPACE], ["ip", "addr", "add", HOST_ADDRESS, "dev",
                                                                     "poulbot_a"],
             ["ip", "link", "set", "poulbot_a", "up", "multicast", "on"],
             ["ip", "netns", "exec", NAMESPACE, "ip", "addr", "add", PEER_ADDRESS, "dev", "poulbot_b"],
             ["ip", "netns", "exec", NAMESPACE, "ip", "link", "set", "poulbot_b", "up", "multicast", "on"],
             ["ip", "netns", "exec", NAMESPACE, "ip", "link", "set", "lo", "up"]]
    return all(run(step).returncode == 0 for step in steps)


def main() -> int:
    with tempfile.TemporaryDirectory() as folder:
        talker, listener, secure = (Path(folder) / name for name in ("talker.py", "listener.py", "secure.py"))
        talker.write_text(TALKER), listener.write_text(LISTENER), secure.write_text(SECURE_NODE)
        peer_host = make_peer_host()
        try:
            for discovery_range in ("SUBNET", "LOCALHOST"):
                process = subprocess.Popen([sys.executable, str(talker), "14"], env=environment(42, discovery_range))
                try:
                    cases = [("this host, same domain", [], 42), ("this host, another domain", [], 43)]
                    if peer_host:
                        cases.append(("a second host (netns), same domain", ["ip", "netns", "exec", NAMESPACE], 42))
                    for what, prefix, domain in cases:
                        result = run(prefix + ["env", f"ROS_DOMAIN_ID={domain}", "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET",
                                               sys.executable, str(listener), "8"],
                                     env=environment(domain, "SUBNET"))
                        print(f"talker range {discovery_range:9}: {what:35} {result.stdout.strip() or result.stderr[-200:]}")
                finally:
                    process.kill(); process.wait()
            if not peer_host:
                print("(no second host: run as root for the network-namespace case)")
            keystore = Path(folder) / "keystore"
            (keystore / "enclaves" / "probe").mkdir(parents=True)
            env = dict(environment(42, "LOCALHOST"), ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY="Enforce",
                       ROS_SECURITY_KEYSTORE=str(keystore))
            result = run([sys.executable, str(secure)], env=env)
            said = result.stdout.strip() or (result.stderr.strip().splitlines() or ["no output"])[-1]
            print(f"DDS security (ROS_SECURITY_ENABLE=true, Enforce): {said}")
        finally:
            if peer_host:
                run(["ip", "netns", "del", NAMESPACE])
    return 0


if __name__ == "__main__":
    sys.exit(main())
