import sys
import time

import torch

torch.set_num_threads(int(sys.argv[1]))
def rate(m, k, n, reps=50):
    a, b = torch.randn(m, k), torch.randn(k, n)
    for _ in range(5): a @ b
    t = time.perf_counter()
    for _ in range(reps): a @ b
    dt = (time.perf_counter() - t) / reps
    return 2 * m * k * n / dt / 1e9, dt * 1e3
for shape in [(4096, 46, 128), (4096, 128, 128), (4096, 128, 6), (128, 4096, 128),
              (4096, 128, 46), (2048, 128, 128)]:
    g, ms = rate(*shape)
    print(f"threads={sys.argv[1]} {shape}: {g:.1f} GFLOP/s {ms:.3f} ms")
x = torch.randn(4096, 128)
t = time.perf_counter()
for _ in range(200): torch.nn.functional.silu(x)
print("silu 4096x128 ms", (time.perf_counter() - t) / 200 * 1e3)
print(torch.__config__.show().splitlines()[3])
