"""Same behaviour on any x86-64 CPU: bf16 only where the CPU has bf16 matrix units (caher.hardware), refused in
one line elsewhere; a sweep's report reads the store the sweep wrote to."""

import os
import subprocess
from pathlib import Path

import pytest

from caher import hardware
from caher.config import Config
from caher.validate import check_hardware

ROOT = Path(__file__).parents[1]
AVX2_ONLY = "fpu sse sse2 avx avx2 fma"  # an AMD EPYC (Zen 2/3) or an older Intel core
AMX = AVX2_ONLY + " avx512f avx512_bf16 amx_bf16 amx_tile"
CAPS = ("ATEN_CPU_CAPABILITY", "DNNL_MAX_CPU_ISA", "ONEDNN_MAX_CPU_ISA")


@pytest.fixture
def cpu(monkeypatch):
    """Fake the CPU's flags (CAHER_CPU_FLAGS) with no kernel caps from the environment."""
    for v in CAPS:
        monkeypatch.delenv(v, raising=False)

    def fake(flags: str):
        monkeypatch.setenv("CAHER_CPU_FLAGS", flags)
    return fake


def bf16_config(device="cpu") -> Config:
    cfg = Config(algo="td3_caher")
    cfg.agent.precision, cfg.device = "bf16", device
    return cfg


@pytest.mark.fast
def test_bf16_units_are_read_from_the_cpu_flags_and_capped_kernels_count_as_none(cpu, monkeypatch):
    cpu(AVX2_ONLY)
    assert not hardware.has_bf16_units()
    cpu(AMX)
    assert hardware.has_bf16_units()
    monkeypatch.setenv("DNNL_MAX_CPU_ISA", "AVX2")  # oneDNN held to its AVX2 kernels: bf16 emulated again
    assert not hardware.has_bf16_units() and "DNNL_MAX_CPU_ISA=AVX2" in hardware.describe()
    monkeypatch.delenv("DNNL_MAX_CPU_ISA")
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "avx2")
    assert not hardware.has_bf16_units()


@pytest.mark.fast
def test_real_cpu_is_described_in_one_line():
    line = hardware.describe()
    assert hardware.cpu_model() in line and f"{os.cpu_count()} cores" in line and "\n" not in line


@pytest.mark.fast
def test_bf16_on_a_cpu_without_units_is_refused_naming_the_slowdown_and_fp32(cpu):
    cpu(AVX2_ONLY)
    with pytest.raises(ValueError) as e:
        check_hardware(bf16_config())
    msg = str(e.value)
    assert "agent.precision=fp32" in msg and "20x slower" in msg and "\n" not in msg
    check_hardware(Config(algo="td3_caher"))  # fp32: fine anywhere
    check_hardware(bf16_config("cuda"))  # a GPU runs bf16 natively
    cpu(AMX)
    check_hardware(bf16_config())  # a CPU with AMX-BF16 may


@pytest.fixture
def run_on(run_python):
    """``run_on(flags, module, *args, cwd=...)``: ``python -m module`` on a CPU with these flags (CAHER_CPU_FLAGS),
    no kernel caps from this environment."""
    def run(flags, module, *args, cwd):
        env = {"CAHER_CPU_FLAGS": flags, **dict.fromkeys(CAPS)}  # None: unset
        return run_python("-m", module, *args, cwd=cwd, env=env, timeout=300)
    return run


def test_caher_train_refuses_bf16_without_units_in_one_line_exit_2_and_writes_nothing(tmp_path, run_on):
    p = run_on(AVX2_ONLY, "experiments.train", "algo=td3_her", "task=push", "agent.precision=bf16", "train.epochs=1",
               f"run_dir={tmp_path / 'run'}", f"mlflow.tracking_uri=sqlite:///{tmp_path}/m.db", cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    last = [x for x in p.stderr.splitlines() if x.strip()][-1]
    assert last.startswith("caher-train: error: agent.precision=bf16") and "agent.precision=fp32" in last
    assert not (tmp_path / "m.db").exists() and not list((tmp_path / "run").glob("*.pt"))


def test_sweep_refuses_bf16_before_anything_starts_and_fp32_plans(tmp_path, run_on):
    p = run_on(AVX2_ONLY, "experiments.sweep", "table1", "profile=smoke", "precision=bf16", f"runs_dir={tmp_path}/runs",
               f"tracking_uri=sqlite:///{tmp_path}/m.db", cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "10 runs ask for bf16" in p.stderr and "precision=fp32" in p.stderr
    assert not (tmp_path / "m.db").exists() and not (tmp_path / "runs").exists()
    p = run_on(AMX, "experiments.sweep", "table1", "profile=smoke", "precision=bf16", "dry_run=true",
               f"runs_dir={tmp_path}/runs", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]  # with bf16 units the same sweep is planned


def make_n(*args) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "TRACKING_URI")}
    p = subprocess.run(["make", "-n", "-W", ".venv/.setup-stamp", *args], cwd=ROOT, capture_output=True, text=True,
                       env=env, timeout=60)
    assert p.returncode == 0, p.stderr
    return p.stdout


@pytest.mark.skipif(subprocess.run(["which", "make"], capture_output=True).returncode != 0, reason="no make")
@pytest.mark.fast
def test_a_sweep_targets_report_reads_the_store_the_sweep_wrote_to():
    out = make_n("reproduce-table1", "PROFILE=smoke", "ARGS=tracking_uri=sqlite:////tmp/other.db only=ddpg")
    sweep = next(x for x in out.splitlines() if "caher-sweep table1" in x)
    assert "tracking_uri=sqlite:////tmp/other.db" in sweep
    report = next(x for x in out.splitlines() if "caher-report build" in x)
    assert "--tracking-uri sqlite:////tmp/other.db" in report
    out = make_n("reproduce-table1", "PROFILE=smoke", "TRACKING_URI=http://127.0.0.1:5050")
    assert "tracking_uri=http://127.0.0.1:5050" in out and "--tracking-uri http://127.0.0.1:5050" in out
    report = next(x for x in make_n("reproduce-table1", "PROFILE=smoke").splitlines() if "caher-report build" in x)
    assert "--tracking-uri" not in report  # the default store, as the sweep's


@pytest.mark.fast
def test_the_plan_scales_the_profiles_epoch_times_to_the_machine_it_runs_on():
    from experiments.estimate import epoch_seconds, estimate_basis

    ref = {"update_ms": 10.0, "step_ms": 1.0, "cpu": "CPU A"}
    profile = {"epoch_s": {"default": 100, "gail": 20}, "probe_ref": ref, "update_share": {"default": 0.8, "gail": 0.25}}
    assert epoch_seconds(profile, None) == {"default": 100.0, "gail": 20.0}  # not probed: as written
    assert epoch_seconds(profile, dict(ref)) == {"default": 100.0, "gail": 20.0}  # the same machine
    slow = {"update_ms": 200.0, "step_ms": 1.0, "cpu": "CPU B"}  # updates 20x slower (bf16 emulated, say)
    got = epoch_seconds(profile, slow)
    assert got["default"] == pytest.approx(100 * (0.8 * 20 + 0.2)) and got["gail"] == pytest.approx(20 * (0.25 * 20 + 0.75))
    assert "CPU A" in estimate_basis(profile, slow) and "CPU B" in estimate_basis(profile, slow)
    assert "0.05x" in estimate_basis(profile, slow)  # updates 0.05x as fast here
    assert "not scaled" in estimate_basis({"probe_ref": {"cpu": "CPU A"}}, slow)
    assert "not recorded" in estimate_basis({}, slow)


@pytest.mark.fast
def test_the_probe_measures_updates_and_env_steps_here():
    from experiments.probe import probe

    p = probe(updates=3, steps=20)
    assert p["update_ms"] > 0 and p["step_ms"] > 0 and p["cpu"] == hardware.describe()


@pytest.mark.fast
def test_the_probe_times_caher_s_own_update_at_the_precision_asked(monkeypatch):
    """The update it times is caher.agent.Agent.update itself (built as caher.algos.OffPolicy builds it), not a copy."""
    from caher.agent import Agent
    from experiments.probe import probe

    seen, real = [], Agent.update
    monkeypatch.setattr(Agent, "update", lambda self, b: seen.append((self.cfg.precision.value, tuple(b["x"].shape)))
                        or real(self, b))
    probe("fp32", updates=4, steps=5)
    assert len(seen) == (4 // 2 + 2) * 2 and {s for s in seen} == {("fp32", (256, 28))}  # policy_delay 2, 2 warm-up rounds
