#!/usr/bin/env python3
"""Materials beyond ../shared/tools/render_btf.py's three, for out-of-sample planner checks
(none is in the planner table, the basis library or any tuned rule): a deep-shadowed matte
fabric, a lacquered wood, a hammered copper and a brushed aluminium, rendered as the shared
data was. Not run in CI (rendering is slow); figures: docs/results/2026-12-18-crossing-contrast.md.

    python3 -m venv .mi && .mi/bin/pip install mitsuba numpy pillow openexr
    for m in deep-fabric lacquer-wood hammered-copper brushed-metal; do
      .mi/bin/python examples/render_materials.py $m 24 32 direct exr out/ --variant scalar_rgb; done

(about 2.5 min each on 2 cores; the LLVM variant of mitsuba 3.9 aborted with the machine's
LLVM 15, "Cannot select: fmaximum", so the scalar one is used.)"""
import os
import sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "tools"))
import numpy as np
import render_btf as rb


class DeepFabric:
    name = "deep-fabric"
    per_unit = 128
    desc = ("Coarse matte basket weave, 3 threads per period, deep gaps: thread height 0.10, "
            "gaps at -0.12 (deep cast shadows), diffuse wool-like albedo with per-thread colour, "
            "roughplastic GGX alpha 0.8 (almost no highlight).")

    def weave(self, X, Y, n=3, amp=0.10, und=0.04, floor=-0.12):
        s, t = X * n, Y * n; i, j = np.floor(s), np.floor(t)
        prof = lambda d: np.sqrt(np.clip(1 - (2 * d / 0.8) ** 2, 0, None))
        cw, cf = prof(t - j - 0.5), prof(s - i - 0.5)
        hw = np.where(cw > 0, amp * cw + und * np.cos(np.pi * (s - 0.5 - j)), floor)
        hf = np.where(cf > 0, amp * cf - und * np.cos(np.pi * (t - 0.5 - i)), floor)
        pal = np.random.default_rng(7).uniform(0.25, 0.6, (n, 3)) * [0.9, 0.6, 0.45]
        col = pal[(i + j).astype(int) % n] * (0.9 + 0.1 * np.sin(30 * np.pi * (X + Y)))[..., None]
        return np.maximum(np.maximum(hw, hf), floor), col

    def height(self, X, Y):
        return self.weave(X, Y)[0]

    def attributes(self, X, Y):
        return {}

    def bsdf(self, mi):
        tex = self.weave(*rb.tex_grid(256))[1].astype(np.float32)
        return {"type": "roughplastic", "distribution": "ggx", "alpha": 0.8,
                "diffuse_reflectance": {"type": "bitmap", "bitmap": mi.Bitmap(tex),
                                        "wrap_mode": "repeat", "raw": True}}


class LacquerWood:
    name = "lacquer-wood"
    per_unit = 128
    desc = ("Lacquered wood: nearly flat (grain relief 0.002), wood-grain albedo from a "
            "stretched noise, clear lacquer roughplastic GGX alpha 0.02 (very sharp highlight).")

    def __init__(self):
        self.grain = rb.FourierNoise(61, 2, 3, modes=16, gain=0.5, aniso=(0.25, 1.0))
        self.fine = rb.FourierNoise(62, 8, 2, modes=16, gain=0.5)

    def height(self, X, Y):
        return 0.002 * np.tanh(self.grain(X, Y)) + 0.0005 * self.fine(X, Y)

    def attributes(self, X, Y):
        return {}

    def bsdf(self, mi):
        X, Y = rb.tex_grid(256)
        g = 0.5 + 0.5 * np.sin(6 * np.pi * Y + 2.0 * self.grain(X, Y))
        col = (np.array([0.35, 0.17, 0.07]) * (0.6 + 0.4 * g)[..., None]).astype(np.float32)
        return {"type": "roughplastic", "distribution": "ggx", "alpha": 0.02,
                "diffuse_reflectance": {"type": "bitmap", "bitmap": mi.Bitmap(col),
                                        "wrap_mode": "repeat", "raw": True}}


class HammeredCopper:
    name = "hammered-copper"
    per_unit = 160
    desc = ("Hammered copper: a field of shallow round dents (depth 0.012, 5 per period), "
            "roughconductor Cu GGX alpha 0.12.")

    def __init__(self):
        self.n = rb.FourierNoise(71, 4, 2, modes=20, gain=0.5)

    def height(self, X, Y):
        s, t = X * 5, Y * 5
        d = np.hypot(s - np.floor(s) - 0.5, t - np.floor(t) - 0.5 + 0.1 * np.sin(2 * np.pi * s))
        return -0.012 * np.clip(1 - (d / 0.5) ** 2, 0, None) + 0.002 * self.n(X, Y)

    def attributes(self, X, Y):
        return {}

    def bsdf(self, mi):
        return {"type": "roughconductor", "material": "Cu", "distribution": "ggx", "alpha": 0.12}


class BrushedMetal:
    name = "brushed-metal"
    per_unit = 160
    desc = ("Brushed aluminium: fine grooves along X (relief 0.003), anisotropic "
            "roughconductor Al GGX alpha_u 0.04 along X, alpha_v 0.3.")

    def __init__(self):
        self.n = rb.FourierNoise(81, 4, 3, modes=24, gain=0.6, aniso=(0.1, 1.0))

    def height(self, X, Y):
        return 0.003 * np.tanh(self.n(X, Y))

    def attributes(self, X, Y):
        return {}

    def bsdf(self, mi):
        return {"type": "roughconductor", "material": "Al", "distribution": "ggx",
                "alpha_u": 0.04, "alpha_v": 0.3}


for m in (DeepFabric, LacquerWood, HammeredCopper, BrushedMetal):
    rb.MATERIALS[m.name] = m

if __name__ == "__main__":
    rb.main()
