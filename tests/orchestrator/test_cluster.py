"""Unit tests of what a sweep checks about a cluster: its store, its storage path and its nodes' resources.

The functions take plain values (node lists as ``ray.nodes()`` returns them,
URIs), so no Ray is needed here; tests/e2e/test_cluster.py runs them against a
real two-node cluster.
"""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator import cluster


def _node(cpu, gpu=0, head=False):
    res = {"CPU": cpu, **({"GPU": gpu} if gpu else {}), **({cluster.HEAD_RESOURCE: 1.0} if head else {})}
    return {"NodeID": f"n{cpu}{gpu}{head}", "Alive": True, "Resources": res}


@pytest.mark.parametrize("uri", ["sqlite:////tmp/x/mlflow.db", "file:///tmp/mlruns"])
def test_a_local_store_is_refused_on_several_nodes(uri):
    with pytest.raises(InputError, match="the Ray cluster has 3 nodes"):
        cluster.check_store(uri, nodes=3, client=False)
    cluster.check_store(uri, nodes=1, client=False)  # one node: the store is on it


def test_a_local_store_is_refused_through_a_ray_client():
    with pytest.raises(InputError, match="through a ray:// address"):
        cluster.check_store("sqlite:////tmp/x.db", nodes=1, client=True)


@pytest.mark.parametrize("uri", ["http://head:5000", "https://mlflow.example", "postgresql://db/mlflow"])
def test_a_server_or_database_store_is_fine_anywhere(uri):
    cluster.check_store(uri, nodes=5, client=True)


def test_a_plain_storage_path_on_several_nodes_is_warned_about(capsys):
    cluster.check_storage("/home/me/ray_results", nodes=2)
    assert "--storage /home/me/ray_results is a plain path" in capsys.readouterr().err
    cluster.check_storage("s3://bucket/tactile", nodes=2)
    cluster.check_storage("/home/me/ray_results", nodes=1)
    assert capsys.readouterr().err == ""


def test_a_trial_no_node_can_hold_is_warned_about(capsys):
    nodes = [_node(4, head=True), _node(8, gpu=1)]
    cluster.check_resources(nodes, cpus=2, gpus=0.25)  # the GPU node fits it
    assert capsys.readouterr().err == ""
    cluster.check_resources(nodes, cpus=16, gpus=0)
    assert "no node of the Ray cluster has 16 CPU(s)" in capsys.readouterr().err
    cluster.check_resources([_node(4, head=True)], cpus=1, gpus=1)
    assert "1 CPU(s) and 1 GPU(s)" in capsys.readouterr().err


def test_the_head_is_found_by_its_resource():
    assert cluster.head_node_id([_node(8, gpu=1), _node(4, head=True)]) == "n40True"
