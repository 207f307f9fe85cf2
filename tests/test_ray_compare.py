"""`etc-marl compare` and `reproduce --backend ray`: the same tables as the local backend, resuming on Ray, and a
worker without the package stopping the run with an error that says what to install. Runs where the ray extra is
installed (CI's second environment, .ci/run)."""

import io
import json
import os
import subprocess
import sys
import textwrap

import pytest

ray = pytest.importorskip("ray")

from etc_marl import preset  # noqa: E402
from etc_marl.analysis.compare import run_compare  # noqa: E402
from etc_marl.analysis.family_compare import run_family_compare  # noqa: E402
from etc_marl.reproduce.experiments import Experiment  # noqa: E402
from etc_marl.reproduce.runner import run_experiment  # noqa: E402
from etc_marl.scenario.families import family  # noqa: E402
from etc_marl.scenario.family import Family  # noqa: E402
from etc_marl.sweep import backend_runner  # noqa: E402

SHORT_DI = preset("di-formation").replace(T=0.4)


def small_family() -> Family:
    """di-formation-family on short missions of 3 or 4 agents."""
    d = family("di-formation-family").to_dict()
    d["T"] = {"choice": [0.2, 0.3]}
    d["formation"] = {"polygon": {"N": [3, 4], "side": 2.0}}
    d["name"] = "small-family"
    return Family(d)


@pytest.fixture(scope="module")
def cluster():
    """One local cluster of 2 CPUs for the module (run_ray uses a session already open as it is)."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR")
    yield
    ray.shutdown()


def test_a_family_compare_on_ray_is_the_local_one_and_resumes(tmp_path, cluster):
    fam = small_family()
    pols = ["analytic", "periodic", "random"]
    local = run_family_compare(fam, pols, 4, tmp_path / "local", progress=False)
    runner = backend_runner("ray", workers=2)
    on_ray = run_family_compare(fam, pols, 4, tmp_path / "ray", progress=False, runner=runner)
    # the summary and the per-draw records, bit for bit (the random points' streams included)
    assert json.dumps(on_ray.rows) == json.dumps(local.rows)
    for name in ("summary.json", "summary.csv", "records.csv", "draws.csv"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
    # a run killed part-way: some batch files present, others missing; the rerun ends with the same table
    files = sorted((tmp_path / "ray" / "batches").glob("*.parquet"))
    for p in files[::3]:
        p.unlink()
    log = io.StringIO()
    again = run_family_compare(fam, pols, 4, tmp_path / "ray", log=log, runner=runner)
    assert f"{len(files) - len(files[::3])} from their batch files" in log.getvalue().splitlines()[-1]
    assert json.dumps(again.rows) == json.dumps(local.rows)


def test_a_preset_compare_on_ray_is_the_local_one(tmp_path, cluster):
    runner = backend_runner("ray")
    local, dom = run_compare(SHORT_DI, ["analytic", "random"], 2, tmp_path / "local", progress=False)
    on_ray, dom_ray = run_compare(SHORT_DI, ["analytic", "random"], 2, tmp_path / "ray", progress=False, runner=runner)
    assert [s.row() for s in on_ray] == [s.row() for s in local] and dom_ray == dom
    assert all((a.P_mean == b.P_mean).all() for a, b in zip(on_ray, local, strict=True))
    for name in ("summary.json", "summary.csv", "records.csv"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name


def test_a_reproduction_on_ray_writes_the_local_csvs(tmp_path, cluster):
    exp = Experiment(
        "tiny",
        "tiny",
        lambda: preset("di-formation").replace(T=0.3),
        lambda quick: [{"eta": 1.0}, {"eta": 9.0}],
        {"eta": "trigger.eta"},
    )
    run_experiment(exp, tmp_path / "local", seeds=2, log=None)
    res = run_experiment(exp, tmp_path / "ray", seeds=2, log=None, runner=backend_runner("ray"))
    assert res["points_run"] == 2
    eps = "tiny_episodes.csv"
    assert (tmp_path / "ray" / eps).read_text() == (tmp_path / "local" / eps).read_text()


#: a worker's sitecustomize that hides etc_marl as a Python without the package would: "No module named 'etc_marl'"
HIDE = """
import sys


class _Hide:
    def find_spec(self, name, path=None, target=None):
        if name == "etc_marl" or name.startswith("etc_marl."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _Hide())
"""


def test_a_cluster_without_the_package_is_told_what_to_install(tmp_path):
    """A worker whose Python cannot import etc_marl (here hidden by a sitecustomize on the workers' PYTHONPATH,
    whether or not the package is installed): a WorkerImportError naming the package and the pip command, not
    the worker's traceback."""
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text(HIDE)
    script = textwrap.dedent(
        f"""
        import ray, sys
        from etc_marl.analysis.family_compare import run_family_compare
        from etc_marl.sweep import backend_runner
        from etc_marl.sweep import ray_backend

        ray_backend.WORKER_ENV["PYTHONPATH"] = {str(hide)!r}
        ray.init(num_cpus=1, include_dashboard=False, logging_level="ERROR")

        def probe():
            try:
                import etc_marl  # noqa: F401
            except ImportError:
                return False
            return True

        if ray.get(ray.remote(probe).options(**ray_backend.worker_options()).remote()):
            print("SKIP: the workers import etc_marl although it is hidden")
            sys.exit(0)
        try:
            run_family_compare("di-formation", ["periodic"], 1, progress=False, runner=backend_runner("ray"))
        except ray_backend.WorkerImportError as err:
            print("ERROR:", err)
        """
    )
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH")) if p)}
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    if done.stdout.startswith("SKIP"):
        pytest.skip(done.stdout.strip())
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ERROR: the Ray workers cannot import etc_marl" in done.stdout
    assert "pip install 'etc_marl[ray]==" in done.stdout and "Traceback" not in done.stdout
