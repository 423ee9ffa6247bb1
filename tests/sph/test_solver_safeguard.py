"""The safeguarded Newton step of the h-rho solve on the neighbourhood that defeated plain Newton.

Row 606570 of the 1e6-particle benchmark galaxy (`gen_data.py --sizes 1000000`, shifted by +50 kpc
into a 100 kpc periodic box): its 787 distances (pc, rounded to float16, sorted) within 1.15 x 580.9 pc,
the first gather when started from h = 300 pc. Plain Newton in ln H jumps between ~40 pc (only the
particle itself inside) and ~500 pc (a clump inside), shrinking the bracket by about 1 % a step.
"""

import base64
import math
import zlib

import numpy as np
import pytest

from snapcheck.sph import _solve, get_kernel
from snapcheck.sph.kernels import jit_kernel_sum as kernel_sum

ROW_606570 = (
    "eNot04lTVmUUB2ASTRnRFLcUaVwGURTcWEozickFzUK+e7/lfu97zrkKueWSSViJSyaW4waMmQYmo6EW6CjqGFiO2+Ce5kKK"
    "4pplJmJaI4jSrzvN8zc8AQF9kk68lTe2VUp8SkJKZkpWyu2UmpR+rgTX665UV77riOuC646r1tXYCINwo5cRafQ2+hsjjSQj"
    "2dBGmjHFmGHMNeYZC42VRraRA18aG4xC2GSUGOXGSaOR2cbsaEabiabHTDXTzEnmZDPdXGsWm9vMX8xL5k2z2vzHfGzWm8/M"
    "AHczd5A72N3RHeaOdMe4LVjsXuUO9cR70j0h3jivy2t787yl3oPeKu91b5xvkG+cb7Zvri/Xt8VX5Cv3XfTd9YVana0eVoSl"
    "rUxrvrXG2mAVWiVWmbXPummF+EP9Ef5If4w/wS/+Rf5c/xf+An8l1PgDVWv1skqCMZCsPMqrLMVKVKpKU1PV+ypdLYBFKlut"
    "UfmqQG1WRep7VarK1AF1SB2GcnVGVcA19buqUw2qmQ7RbXUnHa6j9EAdr4foBD0C3tQe7XOQFpigJ+l39VQ9U8/SGTpL50G+"
    "Xq8L9Ca9S+/We3Sp3q+P6/O6QlfqKn1d33Dc1NVQox/CI12n6/VT3aADqBEFQUsKobbQkTpTF4qgPhBF0RTjiKV4GkSJNIyG"
    "00gaBaNpDCWTST6ySBGRkA3jKY2m0jSaTumUQR/CIsqixfAZfU5LYAVlUw6totW0lvJpHRXQN1RIRVRM22g77aAS2km7aQ+U"
    "/q+M9tKPcBiO0FE6RscdJ+GU4yc4DWfgZzoL56gCLlGl4zJdgSq6SjfoFv0Kt+kO3YNqekAPoZbqHE+onp5BAwVwIw7kxtyE"
    "m0IzDnIEQwtuxa05hNtwW0c7R3vuwJ0codwZwrgLd3V043COgJ7cCyK5D0dxNPflGI6FOH6FB/NQSIRhPJxH8EhI4lEw2jGG"
    "k9kAD3vZxxYTj+c0nsATeTJP4ekwg9/jmTyL0/kDzuDZ/BHP4UyYx/N5AX8CC/lTXgrLeDms4JWcw7m8mtdzgWMjF/Im2Mxb"
    "+Fsu4mLeyjthF+zhMt7Lh/gwl8MxPs4n4DSf4bN8Dir5Mlzhq3CLf4M7/Cff50f8mGv5CT/lBg6QQHlemkJzCZaW0BpCoJ20"
    "l1AJk67QDbpDuPSE3o4oiZa+0s/RXwZILMTBYHlVhshrMhQSHInyhgyDEY4kGS1vS7KMlRRwgQlu8YgXLPCL+i+UkLCIjIPx"
    "kCpp8o5MkIkyDabLTMmA2fKxzJFMmSvzZIFkyRJZCstkuayUbMmRXFkFq2GNfAV5kC/rHF/LeiiQjbJZvoNi2QrbZYeUyC7Z"
    "DaVSJnvlB9kH++WAHJRDckSOygk4CafgtJyV83IBKuSiXJEquSY34Bb8IXflnlTLfamRB/CXPIS/pVbq5InUw1NpkAD7OTsQ"
    "msDzEGQ3t4OhBbxgt7Pb2x3gRehkh9ph8JLd1e5md3f0gF4QBdGOfnZ/ewAMhFg7zo63/wVUApdM"
)
GAMMA_K = get_kernel("wendland_c2").gamma_k
N_NGB = 4.0 * math.pi / 3.0 * (GAMMA_K * 1.2348) ** 3      # SWIFT, eta = 1.2348: 57.27
NORM = get_kernel("wendland_c2").norm
T = N_NGB / (4.0 * math.pi / 3.0 * NORM)                    # target of sum_j f(r_j / H)


def _distances():
    return np.frombuffer(zlib.decompress(base64.b64decode("".join(ROW_606570))), np.float16).astype(np.float64)


def _plain_newton_steps(r, H, hi, tol=1e-4, limit=100):
    """The solver before issue 16: Newton in ln H, bisection only when the step leaves the bracket."""
    lo = 0.0
    for it in range(limit):
        s, ds = kernel_sum(r.size, r, r, 1.0 / H, 0, False)
        lo, hi = (lo, H) if s > T else (H, hi)
        Hn = H * math.exp(min(-(math.log(s) - math.log(T)) * s / ds, 700.0)) if ds > 0 else -1.0
        if not lo < Hn < hi:
            Hn = math.sqrt(lo * hi) if lo > 0 else 0.5 * hi
        if abs(Hn - H) <= tol * H:
            return it + 1
        H = Hn
    return limit


def test_plain_newton_cycles_on_this_neighbourhood():
    r = _distances()
    assert r.size == 787 and r[0] == 0.0
    assert _plain_newton_steps(r, 300.0 * GAMMA_K, 1.15 * 300.0 * GAMMA_K) == 100


@pytest.mark.parametrize("start_h", [0.3, 3.0, 30.0, 100.0, 300.0, 340.0])
def test_safeguarded_newton_converges_from_any_start(start_h):
    r = _distances()
    R = 1.15 * 300.0 * GAMMA_K
    m = np.ones(r.size)
    H, iters, converged, at_min, stalled = _solve._solve_buffer(r.size, r, m, 1.0, R, start_h * GAMMA_K, 0, T,
                                                                 False, 0.0, 1e-4, 100)
    assert converged and not stalled and not at_min
    assert iters <= 25
    s, _ = kernel_sum(r.size, r, m, 1.0 / H, 0, False)
    assert s == pytest.approx(T, rel=5e-4)   # h tolerance 1e-4 x the local slope d ln S / d ln H
