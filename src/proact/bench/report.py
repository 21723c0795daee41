"""Shared formatting of latency benchmarks: percentiles in microseconds, text or JSON."""

from __future__ import annotations

import json
import platform

__all__ = ["machine_info", "print_result"]


def machine_info() -> dict[str, str]:
    import os

    return {
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": str(os.cpu_count()),
        "python": platform.python_version(),
    }


def print_result(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result, indent=2))
        return
    for key, value in result.items():
        if isinstance(value, dict):
            print(f"{key}:")
            for k, v in value.items():
                print(f"  {k:<10} {v:.1f}" if isinstance(v, float) else f"  {k:<10} {v}")
        else:
            print(f"{key:<12} {value}")
