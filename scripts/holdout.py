"""Hold-out seed sets: the same SplitMix64 draws as ``crates/aimd-core/tests/common/mod.rs``.

A documented number is chosen (settings, margins, burn-ins) on one seed set and then stated
and tested on a hold-out set from :func:`hold_out_seeds`, which played no part in the choice.
"""

from __future__ import annotations

MASK = (1 << 64) - 1


def hold_out_seeds(key: int, count: int) -> list[int]:
    """``count`` 31-bit seeds drawn by SplitMix64 from ``key``."""
    state, out = key & MASK, []
    for _ in range(count):
        state = (state + 0x9E3779B97F4A7C15) & MASK
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        out.append((z ^ (z >> 31)) >> 33)
    return out


if __name__ == "__main__":
    import sys

    print(hold_out_seeds(int(sys.argv[1]), int(sys.argv[2])))
