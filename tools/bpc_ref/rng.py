"""Portable seeded normal generator shared bit-for-bit with C++ (include/bpc/sampler/rng.hpp).

SplitMix64 produces 64-bit words; a uniform in (0, 1) is ((x >> 11) + 0.5) / 2^53; normals come from
Box-Muller in float64, both outputs used (cos first, then sin), rounded to float32 at the end.
"""
import math

import numpy as np

_MASK = (1 << 64) - 1


class Rng:
    def __init__(self, seed):
        self.state = seed & _MASK

    def next_u64(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & _MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        return z ^ (z >> 31)

    def uniform(self):
        return ((self.next_u64() >> 11) + 0.5) / float(1 << 53)

    def normal(self, n):
        """n standard normals as float32."""
        out = np.empty(n, dtype=np.float64)
        i = 0
        while i < n:
            u1, u2 = self.uniform(), self.uniform()
            r = math.sqrt(-2.0 * math.log(u1))
            out[i] = r * math.cos(2 * math.pi * u2)
            if i + 1 < n:
                out[i + 1] = r * math.sin(2 * math.pi * u2)
            i += 2
        return out.astype(np.float32)
