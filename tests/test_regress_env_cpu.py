"""Hash equality is keyed by the CPU's SIMD features (bench.regress.env)."""

from __future__ import annotations

import copy

from bench.regress.env import describe_difference, env_key


def _env(simd: list[str] | None) -> dict:
    env = {"gl": {"renderer": "llvmpipe", "version": "4.5", "vendor": "Mesa", "backend": "egl"},
           "packages": {"mujoco": "4.0.1"}, "python": "3.11.7", "machine": "x86_64",
           "platform": "linux"}
    if simd is not None:
        env["cpu"] = {"model": "x", "simd": simd}
    return env


def test_simd_features_are_part_of_the_key() -> None:
    a, b = _env(["avx", "avx2", "fma"]), _env(["avx", "avx2", "avx512f", "fma"])
    assert env_key(a) != env_key(b)
    assert any("SIMD" in line and "avx512f" in line for line in describe_difference(a, b))
    same = copy.deepcopy(a)
    same["cpu"]["model"] = "another name"  # the model string alone does not break equality
    assert env_key(same) == env_key(a) and describe_difference(same, a) == []


def test_a_baseline_without_a_cpu_record_never_matches_exactly() -> None:
    old, new = _env(None), _env(["avx2"])
    assert env_key(old) != env_key(new)
    assert any("not recorded" in line for line in describe_difference(new, old))
