"""A real two-node Ray cluster on 127.0.0.1, as a separate process for the e2e tests.

    python tests/e2e/ray_cluster.py CLIENT_PORT

Starts a head node (1 CPU, with a Ray Client server on CLIENT_PORT) and one
worker node (1 CPU) with ``ray.cluster_utils.Cluster``, Ray's own tool for a
multi-node cluster on one machine, prints one JSON line (the GCS address, both
node ids and their IP addresses), then reads commands from stdin: ``kill-worker`` kills every
process of the worker node at once (SIGKILL, as a lost machine), ``stop`` (or
the end of stdin) shuts the cluster down and exits.

Why not ``ray start``: with ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, which
keeps Ray's services on loopback, ``ray start --address`` refuses to start a
worker node.  The nodes here are the same processes (GCS, raylets, workers)
that ``ray start`` would run, only launched from Python.  Run it with
``RAY_TMPDIR`` set to a private folder, so that it does not touch the
machine's other Ray instances or its default ``/tmp/ray`` address file.
"""

from __future__ import annotations

import json
import os
import sys


def main() -> None:
    if os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER") != "0" or "RAY_TMPDIR" not in os.environ:
        sys.exit("set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 and RAY_TMPDIR")
    from ray.cluster_utils import Cluster

    cluster = Cluster(
        initialize_head=True,
        shutdown_at_exit=True,
        head_node_args={
            "num_cpus": 1,
            "node_ip_address": "127.0.0.1",
            "include_dashboard": False,
            "ray_client_server_port": int(sys.argv[1]),
            # A killed node is declared dead after 5 missed health checks: 5 s, not Ray's 15.
            "_system_config": {"health_check_period_ms": 1000},
        },
    )
    worker = cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
    cluster.wait_for_nodes()
    print(
        json.dumps(
            {
                "gcs": cluster.address,
                "head": cluster.head_node.node_id,
                "worker": worker.node_id,
                "nodes": [n.node_ip_address for n in cluster.list_all_nodes()],
            }
        ),
        flush=True,
    )
    for line in sys.stdin:
        if line.strip() == "kill-worker":
            cluster.remove_node(worker, allow_graceful=False)
            print("killed", flush=True)
        elif line.strip() == "stop":
            break
    cluster.shutdown()


if __name__ == "__main__":
    main()
