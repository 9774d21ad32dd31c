"""The same study on a Dask LocalCluster (loopback) gives the serial table exactly, also when a
worker process is killed mid-study (its tasks are re-run elsewhere, none lost)."""
import os
import signal

import pytest

from delta_core.study import execute, spec_from_mapping

distributed = pytest.importorskip("distributed", reason="needs dask.distributed (pip install 'dask[distributed]')")

SPEC = dict(name="dask", robot="3rus", duration=1.0, t_from=0.5, seed=5, samples=16, torque_limit=17.5,
            design_model=2, uncertainty=dict(mass=0.2, payload=[0, 0.2], viscous=[0, 0.05], noise_q=1e-5,
                                             disturbance=[0, 1]),
            grid=dict(controller=["pd", "smc"]))


@pytest.fixture(scope="module")
def client():
    from delta_core.study.execution import local_cluster

    cluster = local_cluster(2)
    c = distributed.Client(cluster)
    assert all(a.startswith("tcp://127.0.0.1:") for a in c.scheduler_info()["workers"])
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def serial():
    spec = spec_from_mapping(SPEC)
    return spec, execute(spec, scheduler="serial", runs_per_chunk=4).results


def test_local_cluster_equals_serial(client, serial):
    spec, ref = serial
    res = execute(spec, client=client, runs_per_chunk=4)
    assert res.tasks == 8
    assert repr(res.results) == repr(ref)      # repr: NaN (t_diverged of a run that held) equals NaN


def test_killed_worker_loses_no_run(client, serial):
    spec, ref = serial
    killed = []

    def kill_one(fraction, note):
        if not killed and fraction < 1.0:
            pids = client.run(os.getpid)
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append((victim, fraction))

    res = execute(spec, client=client, runs_per_chunk=4, progress=kill_one)
    assert killed, "the study ended before a worker could be killed"
    assert len(res.results) == spec.runs
    assert repr(res.results) == repr(ref)
