"""What this CPU is and whether it runs bfloat16 matrix products natively.

Without bf16 matrix units (Intel AMX-BF16, or AVX512-BF16 on Intel and AMD Zen 4+) torch emulates bf16
matmuls, and ``agent.precision=bf16`` becomes the slowest way to train: on a 2-core AMD EPYC with AVX2
only, one td3_caher update took 308 ms in bf16 against 15 ms in fp32 (1 thread), a 256x256 matmul
24.6 ms against 0.38 ms. :func:`check_precision` refuses bf16 there before any training starts.

Detection reads the CPU flags (``/proc/cpuinfo`` on Linux) and what the kernels may use: torch's
``ATEN_CPU_CAPABILITY`` and oneDNN's ``DNNL_MAX_CPU_ISA`` can cap a CPU that has the units to its
AVX2 code paths, and then bf16 is emulated there too. ``CAHER_CPU_FLAGS`` (space-separated flags)
replaces the flags read from the CPU, for tests and for machines whose flags cannot be read.
"""

from __future__ import annotations

import os
import platform
from functools import lru_cache

BF16_FLAGS = ("amx_bf16", "avx512_bf16")
# Measured on a 2-core AMD EPYC (AVX2 only), torch 2.13.0, 1 thread: one td3_caher update, bf16 / fp32.
BF16_SLOWDOWN = "about 20x slower (308 ms against 15 ms per td3_caher update, measured on an AVX2-only AMD EPYC)"
_CAPPED_ISA = ("default", "avx2", "avx", "sse41", "sse4_1")  # ISA caps below AVX-512: no bf16 matrix kernels


@lru_cache(maxsize=1)
def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of ``/proc/cpuinfo`` ({} where there is none)."""
    out: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if not line.strip():
                    if out:
                        break
                    continue
                k, _, v = line.partition(":")
                out.setdefault(k.strip(), v.strip())
    except OSError:
        pass
    return out


def cpu_flags() -> set[str]:
    """The CPU's feature flags (``CAHER_CPU_FLAGS`` overrides them)."""
    fake = os.environ.get("CAHER_CPU_FLAGS")
    if fake is not None:
        return set(fake.split())
    info = _cpuinfo()
    return set((info.get("flags") or info.get("Features") or "").split())


def cpu_model() -> str:
    """The CPU's model name, e.g. ``AMD EPYC`` or ``Intel(R) Xeon(R) Platinum 8488C``."""
    info = _cpuinfo()
    return info.get("model name") or info.get("Model") or platform.processor() or platform.machine() or "unknown"


def kernel_isa() -> str:
    """The instruction set torch's CPU kernels run with here (``AVX2``, ``AVX512``, ...), as torch reports it."""
    try:
        import torch

        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # torch missing or too old to say
        return "unknown"


def isa_capped() -> str | None:
    """The environment variable that caps the kernels below AVX-512, as ``NAME=value``, or None."""
    for var in ("ATEN_CPU_CAPABILITY", "DNNL_MAX_CPU_ISA", "ONEDNN_MAX_CPU_ISA"):
        v = os.environ.get(var, "").strip().lower()
        if v in _CAPPED_ISA:
            return f"{var}={os.environ[var]}"
    return None


def has_bf16_units() -> bool:
    """Whether bf16 matrix products run natively here: the CPU has AMX-BF16 or AVX512-BF16 and no
    environment variable caps the kernels to an older instruction set."""
    return bool(set(BF16_FLAGS) & cpu_flags()) and isa_capped() is None


def describe() -> str:
    """One line naming this CPU for logs and provenance: model, cores, kernel ISA, bf16 units."""
    units = [f for f in BF16_FLAGS if f in cpu_flags()]
    cap = isa_capped()
    return (f"{cpu_model()}, {os.cpu_count()} cores, kernels {kernel_isa()}, "
            f"bf16 units: {' '.join(units) if units else 'none'}" + (f" (capped by {cap})" if cap else ""))


def check_precision(precision: str, device: str) -> None:
    """Refuse (``ValueError``, one line) bf16 on a CPU device that has no bf16 matrix units. CUDA may run bf16;
    ``auto`` is CUDA where torch sees a GPU."""
    device = str(getattr(device, "value", device))
    if str(getattr(precision, "value", precision)) != "bf16" or device == "cuda":
        return
    if device == "auto":
        import torch

        if torch.cuda.is_available():
            return
    if has_bf16_units():
        return
    cap = isa_capped()
    why = f"kernels capped by {cap}" if cap else f"this CPU ({cpu_model()}) has no AMX-BF16 or AVX512-BF16"
    raise ValueError(f"agent.precision=bf16 on the CPU is refused here: {why}, so bf16 is emulated, "
                     f"{BF16_SLOWDOWN}: use agent.precision=fp32 (or bf16 with device=cuda)")
