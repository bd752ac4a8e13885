"""Benchmark of a study's PNG charts (``sweeps/raster.py``), measured side by side in one process:

    python benchmarks/bench_charts.py                # the payload example's 7 charts, best of 7 rounds
    python benchmarks/bench_charts.py --rounds 15

The payload example (``examples/sweep_payload.toml``) is run once on the kernel (in this process, no
FMU), then, in rounds that take turns:

* **the 7 charts** as ``stewart-sweep`` draws them (``sweeps.results.chart_jobs``), one after another
  in this process: shapes at twice the size, reduced, the text drawn on the reduced image, PNG written;
* the same charts **without their text** (``Chart.save`` given no labels): what the text costs;
* **deflating the charts' rows** (each row led by its filter byte, as in the PNG's IDAT) by zlib at
  level 1 and by ISA-L (python-isal) at level 1: time and bytes, and both streams checked to inflate
  back to the same rows.

Each figure is the best round (the machine's load only lengthens a round).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import zlib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=7, help="rounds of each measurement (default 7)")
    args = ap.parse_args(argv)

    import numpy as np
    from PIL import Image

    from sweeps import raster
    from sweeps.analysis import DEFAULT_OBJECTIVES
    from sweeps.case import run_batch
    from sweeps.cluster import Summaries
    from sweeps.design import load_study
    from sweeps.results import chart_jobs

    study = load_study(REPO / "examples" / "sweep_payload.toml", progress=False)
    rows = run_batch(study.cases, None)
    summaries = Summaries()
    for row in rows:
        summaries.add(row)
    raster.load_pillow()
    best: dict[str, float] = {}

    def keep(label: str, seconds: float) -> None:
        best[label] = min(best.get(label, float("inf")), seconds)

    real_save = raster.Chart.save

    def save_without_text(chart, path):
        chart._labels = []
        return real_save(chart, path)

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        jobs = chart_jobs(study, summaries.rows(), out, DEFAULT_OBJECTIVES, [], summaries.fronts)
        for _label, fn in jobs:                      # warm-up: fonts, caches
            fn()
        framed = []
        for path in sorted(out.glob("*.png")):
            with Image.open(path) as im:
                rgb = np.asarray(im.convert("RGB"))
            h, w, _ = rgb.shape
            f = np.zeros((h, 3 * w + 1), dtype=np.uint8)
            f[:, 1:] = rgb.reshape(h, 3 * w)
            framed.append(f.tobytes())
        try:
            from isal import isal_zlib
        except ImportError:
            isal_zlib = None
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            for _label, fn in jobs:
                fn()
            keep("charts", time.perf_counter() - t0)
            raster.Chart.save = save_without_text
            try:
                t0 = time.perf_counter()
                for _label, fn in jobs:
                    fn()
                keep("charts without text", time.perf_counter() - t0)
            finally:
                raster.Chart.save = real_save
            t0 = time.perf_counter()
            z = [zlib.compress(d, 1) for d in framed]
            keep("zlib", time.perf_counter() - t0)
            if isal_zlib is not None:
                t0 = time.perf_counter()
                i = [isal_zlib.compress(d, 1) for d in framed]
                keep("isal", time.perf_counter() - t0)
        assert all(zlib.decompress(c) == d for c, d in zip(z, framed, strict=True))
        if isal_zlib is not None:
            assert all(zlib.decompress(c) == d for c, d in zip(i, framed, strict=True))

    print(f"the payload example's {len(jobs)} charts, one process, best of {args.rounds} rounds:")
    print(f"  drawn and written                      {1e3 * best['charts']:7.1f} ms")
    print(f"  the same without their text            {1e3 * best['charts without text']:7.1f} ms "
          f"(text: {1e3 * (best['charts'] - best['charts without text']):.1f} ms)")
    raw = sum(map(len, framed))
    print(f"deflating their rows ({raw / 1e6:.1f} MB):")
    print(f"  zlib, level 1                          {1e3 * best['zlib']:7.1f} ms   {sum(map(len, z)) / 1e3:7.1f} kB")
    if isal_zlib is not None:
        print(f"  ISA-L, level 1                         {1e3 * best['isal']:7.1f} ms   "
              f"{sum(map(len, i)) / 1e3:7.1f} kB   ({best['zlib'] / best['isal']:.1f}x faster)")
    else:
        print("  ISA-L: not installed (the [sweep] extra has it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
