"""The hidden-line pass of layout.py compiled (numba), giving the same intervals bit for bit.

Imported only when numba is importable.  layout.visible_intervals scans the profiles front to
back and, at each profile, updates the envelope of every interval k (between cells k and k+1)
at once with NumPy.  The intervals never interact, so here each interval is scanned front to
back on its own, in parallel threads (prange over k), with the same arithmetic in the same
order: the envelope's breakpoints T and values V, the first and last breakpoint on or above the
envelope, the crossings by linear interpolation, and max(E, L) replacing the breakpoints inside
the visible interval by its two ends.
"""
import numba
import numpy as np


@numba.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def intervals(Yz, seg, first, stop, t0, t1):
    """Visible [t0, t1] of every segment of intervals first..stop-1 (t0, t1: (D, M) arrays,
    NaN on entry).  Yz: (D, K) drawn heights with 0 where not valid; seg: (D, M) segments."""
    D = Yz.shape[0]
    for k in numba.prange(first, stop):
        T = np.zeros(D + 2)
        V = np.zeros(D + 2)
        T_new = np.zeros(D + 2)
        V_new = np.zeros(D + 2)
        n = 0
        for d in range(D):
            if not seg[d, k]:
                continue
            a = Yz[d, k]
            slope = Yz[d, k + 1] - a
            if n == 0:
                t_lo, t_hi, i, j = 0.0, 1.0, 0, -1
            else:
                i, j = -1, -1
                for q in range(n):
                    if a + slope * T[q] - V[q] >= 0:  # ties are visible
                        if i < 0:
                            i = q
                        j = q
                if i < 0:
                    continue  # hidden: no breakpoint on or above the envelope
                im = max(i - 1, 0)
                jp = min(j + 1, n - 1)
                f_i = a + slope * T[i] - V[i]
                f_j = a + slope * T[j] - V[j]
                if i > 0:
                    f_im = a + slope * T[im] - V[im]
                    t_lo = T[im] + (T[i] - T[im]) * (f_im / (f_im - f_i))
                else:
                    t_lo = T[i]
                if j < n - 1:
                    f_jp = a + slope * T[jp] - V[jp]
                    t_hi = T[j] + (T[jp] - T[j]) * (f_j / (f_j - f_jp))
                else:
                    t_hi = T[j]
            t0[d, k] = t_lo
            t1[d, k] = t_hi
            if not t_hi > t_lo:
                continue  # a single touching point leaves E as it is
            # max(E, L): breakpoints 0..i-1, then t_lo and t_hi, then j+1..n-1.
            m = 0
            for q in range(i):
                T_new[m] = T[q]
                V_new[m] = V[q]
                m += 1
            T_new[m] = t_lo
            V_new[m] = a + slope * t_lo
            T_new[m + 1] = t_hi
            V_new[m + 1] = a + slope * t_hi
            m += 2
            for q in range(j + 1, n):
                T_new[m] = T[q]
                V_new[m] = V[q]
                m += 1
            for q in range(m):
                T[q] = T_new[q]
                V[q] = V_new[q]
            n = m
