"""`etc-marl sweep --backend ray`: the same table as the local backend, resuming on Ray, and the workers' threads
(one numba thread, numba's workqueue layer, etc_marl's serial kernel). Runs where the ray extra is installed
(CI's second environment, .ci/run)."""

import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("pyarrow")

from etc_marl.sweep import run_sweep  # noqa: E402
from etc_marl.sweep.ray_backend import WORKER_ENV, worker_options  # noqa: E402

SPEC = """
scenario = ["di-formation", "ss-formation"]
[seeds]
count = 3
per_batch = 2
[grid]
"perturbation.dmax" = [1.0, 3.0]
[policies]
analytic = [5.0]
periodic = [10]
random = [0.05]
"""


@pytest.fixture(scope="module")
def cluster():
    """One local cluster of 2 CPUs for the module (run_ray uses a session already open as it is)."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR")
    yield
    ray.shutdown()


def test_ray_and_local_sweeps_give_the_same_table(tmp_path, cluster):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    local = run_sweep(spec, tmp_path / "local", progress=False)
    on_ray = run_sweep(spec, tmp_path / "ray", backend="ray", workers=2, progress=False)
    assert on_ray.ran == local.ran == 24
    assert on_ray.table.num_rows == 36
    assert on_ray.table.equals(local.table)  # every column, bit for bit, random policy included
    # lost batches are rerun on Ray, and the table is the same again
    files = sorted((tmp_path / "ray" / "batches").glob("*.parquet"))
    for p in files[::5]:
        p.unlink()
    again = run_sweep(spec, tmp_path / "ray", backend="ray", resume=True, progress=False)
    assert again.ran == len(files[::5]) and again.reused == 24 - again.ran
    assert again.table.equals(local.table)


def test_workers_run_one_numba_thread(cluster):
    def probe():  # defined here: cloudpickle sends a nested function by value (the workers cannot import tests/)
        import os

        import numba

        import etc_marl

        return {k: os.environ.get(k) for k in WORKER_ENV}, numba.config.NUMBA_NUM_THREADS, etc_marl.get_num_threads()

    env, numba_threads, etc_threads = ray.get(ray.remote(probe).options(**worker_options()).remote())
    assert env == WORKER_ENV
    assert numba_threads == 1 and etc_threads == 1


def test_train_front_on_tune_sets_each_trials_seed_and_resumes(tmp_path, cluster):
    pytest.importorskip("stable_baselines3")
    import json

    import numpy as np

    from etc_marl import preset
    from etc_marl.learning.config import FrontConfig, TrainConfig
    from etc_marl.learning.training import train
    from etc_marl.sweep.tune_front import train_front_ray

    sc = preset("di-formation").replace(T=0.4)
    tc = TrainConfig(timesteps=384, num_envs=2, eval_seeds=2, progress=False)
    cfg = FrontConfig(lams=(0.01,), action_modes=("eta",), out=str(tmp_path / "front"), train=tc)
    paths = train_front_ray(sc, cfg, seeds=[0, 1], workers=2)
    assert [p.parent.name for p in paths] == ["eta_lam0.01_seed0", "eta_lam0.01_seed1"]
    assert [json.loads(p.with_suffix(".json").read_text())["seed"] for p in paths] == [0, 1]
    # the trial's seed decides the run: seed 0 on Tune is seed 0 here, weight for weight
    here = train(sc, tc, action_mode="eta", lam=0.01, seed=0, out=str(tmp_path / "here"))
    a, b = np.load(paths[0]), np.load(here)
    assert sorted(a.files) == sorted(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    assert not all(np.array_equal(a[k], np.load(paths[1])[k]) for k in a.files)
    # resuming: a finished run is not trained again, a lost one is
    stamp = paths[0].stat().st_mtime_ns
    paths[1].unlink()
    again = train_front_ray(sc, cfg, seeds=[0, 1], workers=2)
    assert again == paths and paths[1].exists() and paths[0].stat().st_mtime_ns == stamp
