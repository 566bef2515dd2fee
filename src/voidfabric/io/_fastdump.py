"""Compiled (numba) parsing of the numeric body of text dumps: line finding and
correctly rounded decimal -> binary64 conversion, for :mod:`voidfabric.io.lammps`.

The kernels accept only a plain subset of what Python's ``float()`` reads (``[+-]digits[.digits]
[(e|E)[+-]digits]`` with a normal binary64 result); on anything else
they report failure and the caller falls back to the general (Python) parser, which also
words the error messages. So the fast route can only ever give the bits ``float()`` gives, or
hand over.

Decimal to binary. A token is w 10^q with w < 2^64 an integer. When w <= 2^53 and
|q| <= 22, w and 10^|q| are exact doubles and one IEEE multiply or divide rounds correctly
(Clinger's fast path). Otherwise, with w normalised to wn = w 2^lz in [2^63, 2^64) and
T_q = floor(5^q 2^-e_q) in [2^127, 2^128) (an exact integer table, built here with Python's
integers), the exact value is wn T_q' 2^(e_q + q - lz) with T_q <= T_q' < T_q + 1, so the
192-bit product P = wn T_q brackets it: P <= exact < P + wn. The top 54 bits of P (53 for the
significand, one rounding bit) decide the rounding unless the bracket straddles a decision
point: a carry from the low bits into the rounding bit (round-down case), or an exact
midpoint where T_q is not exact (q < 0 or q > 55); those rare tokens fail over to ``float()``.
Round half to even is applied where T_q is exact. Subnormal, infinite and zero-underflow
results fail over too (the general parser then reads or refuses them). Digits after the 19th
are dropped: the value then lies strictly between w 10^q and (w + 1) 10^q (when a dropped
digit is nonzero), and it is taken only where both ends round to the same double.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["P10", "POW5", "BlockLines", "find_lines", "parse_rows", "skip_lines"]

Q_MIN, Q_MAX = -340, 308  # decimal exponents with a table entry; others fail over
BLOCK = 1 << 22  # bytes read at a time by the dump reader


def _pow5_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hi, lo, e) per q in [Q_MIN, Q_MAX]: floor(5^q 2^-e) = hi 2^64 + lo in [2^127, 2^128)."""
    qs = range(Q_MIN, Q_MAX + 1)
    hi = np.empty(len(qs), dtype=np.uint64)
    lo = np.empty(len(qs), dtype=np.uint64)
    ex = np.empty(len(qs), dtype=np.int64)
    mask = (1 << 64) - 1
    for k, q in enumerate(qs):
        if q >= 0:
            p = 5**q
            b = p.bit_length()
            t = p << (128 - b) if b <= 128 else p >> (b - 128)
            e = b - 128
        else:
            p = 5 ** (-q)
            b = p.bit_length()  # 2^(b-1) < p < 2^b, so 2^127 < 2^(127+b) / p < 2^128
            t = (1 << (127 + b)) // p
            e = -(127 + b)
        assert (1 << 127) <= t < (1 << 128)
        hi[k], lo[k], ex[k] = t >> 64, t & mask, e
    return hi, lo, ex


POW5 = _pow5_table()

_M32 = np.uint64(0xFFFFFFFF)
_U32 = np.uint64(32)


@njit(cache=True, inline="always")
def _mul128(a, b):
    """Full 64 x 64 -> 128-bit product of uint64 a, b as (high, low)."""
    a0 = a & _M32
    a1 = a >> _U32
    b0 = b & _M32
    b1 = b >> _U32
    p00 = a0 * b0
    p01 = a0 * b1
    p10 = a1 * b0
    p11 = a1 * b1
    mid = (p00 >> _U32) + (p01 & _M32) + (p10 & _M32)
    lo = (p00 & _M32) | (mid << _U32)
    hi = p11 + (p01 >> _U32) + (p10 >> _U32) + (mid >> _U32)
    return hi, lo


@njit(cache=True, inline="always")
def _clz(x):
    """Leading zero bits of a nonzero uint64."""
    n = 0
    while (x >> np.uint64(63)) == np.uint64(0):
        x = x << np.uint64(1)
        n += 1
    return n


P10 = np.array([1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13,
                 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22])


@njit(cache=True, inline="always")
def _to_bits(w, q, neg, thi, tlo, tex, p10q):
    """(-1)^neg w 10^q correctly rounded to binary64: (status, value, bits); status 0 = not
    done here, 1 = the double ``value``, 2 = the double whose IEEE bits are ``bits``.
    ``thi, tlo, tex`` are the table entry of q (any values when q is out of the table) and
    ``p10q`` = 10^|q| (any value when |q| > 22). Scalars only: no array references, so no
    reference counting in the caller's loop."""
    sign = np.uint64(1) << np.uint64(63) if neg else np.uint64(0)
    if w == np.uint64(0):
        return 2, 0.0, sign
    if w <= np.uint64(9007199254740992) and q >= -22 and q <= 22:
        v = float(w)
        if q >= 0:
            v = v * p10q
        else:
            v = v / p10q
        if neg:
            v = -v
        return 1, v, np.uint64(0)
    if q < Q_MIN or q > Q_MAX:
        return 0, 0.0, np.uint64(0)
    lz = _clz(w)
    wn = w << np.uint64(lz)
    # P = wn (thi 2^64 + tlo) = x2 2^128 + x1 2^64 + x0
    h1, l1 = _mul128(wn, thi)
    h0, l0 = _mul128(wn, tlo)
    x0 = l0
    x1 = l1 + h0
    carry = np.uint64(1) if x1 < l1 else np.uint64(0)
    x2 = h1 + carry
    upper = x2 >> np.uint64(63)  # top bit of P at 191 (1) or 190 (0)
    sh = np.uint64(9) + upper
    top = x2 >> sh  # 54 bits
    low_mask = (np.uint64(1) << sh) - np.uint64(1)
    rlow = x2 & low_mask
    m = top >> np.uint64(1)
    rbit = top & np.uint64(1)
    if rbit == np.uint64(0):
        # exact value in [P, P + wn): a carry into the rounding bit would change the decision
        if rlow == low_mask and x1 == np.uint64(0xFFFFFFFFFFFFFFFF) and x0 + wn < x0:
            return 0, 0.0, np.uint64(0)
    else:
        if rlow == np.uint64(0) and x1 == np.uint64(0) and x0 == np.uint64(0):
            if q < 0 or q > 55:  # table inexact: a midpoint or above it
                return 0, 0.0, np.uint64(0)
            m = m + (m & np.uint64(1))  # tie, to even
        else:
            m = m + np.uint64(1)
    # value = m 2^E with E = 138 + upper + e_q + q - lz (m counted from bit 138 + upper of P)
    e2 = 138 + int(upper) + tex + q - lz
    if m == (np.uint64(1) << np.uint64(53)):
        m = np.uint64(1) << np.uint64(52)
        e2 += 1
    biased = e2 + 52 + 1023
    if biased < 1 or biased > 2046:
        return 0, 0.0, np.uint64(0)
    bits = (np.uint64(biased) << np.uint64(52)) | (m & np.uint64(0xFFFFFFFFFFFFF))
    return 2, 0.0, bits | sign


@njit(cache=True, inline="always")
def _is_space(c):
    return c == 32 or (9 <= c <= 13)


@njit(cache=True)
def parse_rows(buf, start, end, nrows, ncol, used, out, out_bits, thi, tlo, tex, p10, at_eof):
    """Parse ``nrows`` lines from ``buf[start:end]`` (uint8), ``ncol`` whitespace-separated
    tokens each, into ``out`` (nrows, ncol) float64 for the columns with ``used[c]``
    (``out_bits`` is ``out.view(np.uint64)``, the same memory), in one pass over the bytes.

    Returns (code, pos): code -1 on success, pos then just past the last line; -2 where
    ``buf`` ends before the nrows lines do and ``at_eof`` is False (read more, call again);
    else the 0-based row where the fast route gives up (a line starting with ``ITEM:``, a
    wrong token count, a token it does not read, the end of the file: see the module
    docstring). With ``at_eof`` the end of ``buf`` ends the last line."""
    i = start
    for r in range(nrows):
        if i >= end:
            return (r if at_eof else -2), i
        if (i + 5 <= end and buf[i] == 73 and buf[i + 1] == 84 and buf[i + 2] == 69
                and buf[i + 3] == 77 and buf[i + 4] == 58):  # "ITEM:"
            return r, i
        col = 0
        while True:
            while i < end and buf[i] != 10 and _is_space(buf[i]):
                i += 1
            if i >= end:
                if not at_eof:
                    return -2, i
                break
            if buf[i] == 10:
                break
            if col >= ncol:
                return r, i
            if not used[col]:
                while i < end and not _is_space(buf[i]):
                    i += 1
                if i >= end and not at_eof:
                    return -2, i
            else:
                j = end  # the token: [+-]digits[.digits][(e|E)[+-]digits], then a space
                neg = False
                c = buf[i]
                if c == 45 or c == 43:  # - +
                    neg = c == 45
                    i += 1
                w = np.uint64(0)
                sticky = False  # nonzero digits dropped after the 19th
                nd = 0  # significant digits kept in w
                digits = 0  # mantissa digits seen
                q = 0
                while i < j and buf[i] >= 48 and buf[i] <= 57:
                    d = buf[i] - 48
                    digits += 1
                    if nd == 19:  # beyond 19 digits: dropped (w 10^q too small by < 10^q)
                        q += 1
                        if d != 0:
                            sticky = True
                    elif nd > 0 or d != 0:
                        w = w * np.uint64(10) + np.uint64(d)
                        nd += 1
                    i += 1
                if i < j and buf[i] == 46:  # .
                    i += 1
                    while i < j and buf[i] >= 48 and buf[i] <= 57:
                        d = buf[i] - 48
                        digits += 1
                        if nd == 19:
                            if d != 0:
                                sticky = True
                        elif nd > 0 or d != 0:
                            w = w * np.uint64(10) + np.uint64(d)
                            nd += 1
                            q -= 1
                        else:
                            q -= 1
                        i += 1
                if digits == 0:
                    return (-2 if i >= end and not at_eof else r), i
                if i < j and (buf[i] == 101 or buf[i] == 69):  # e E
                    i += 1
                    eneg = False
                    if i < j and (buf[i] == 45 or buf[i] == 43):
                        eneg = buf[i] == 45
                        i += 1
                    ed = 0
                    ev = 0
                    while i < j and buf[i] >= 48 and buf[i] <= 57:
                        if ev < 100000:
                            ev = ev * 10 + (buf[i] - 48)
                        ed += 1
                        i += 1
                    if ed == 0:
                        return (-2 if i >= end and not at_eof else r), i
                    if eneg:
                        q -= ev
                    else:
                        q += ev
                if i < end and not _is_space(buf[i]):
                    return r, i
                if i >= end and not at_eof:
                    return -2, i
                k = q - Q_MIN
                if k < 0 or q > Q_MAX:
                    k = 0
                aq = q if q >= 0 else -q
                p10q = p10[aq] if aq <= 22 else 1.0
                st, v, bits = _to_bits(w, q, neg, thi[k], tlo[k], tex[k], p10q)
                if st == 0:
                    return r, i
                if sticky:  # the value lies strictly between w 10^q and (w + 1) 10^q
                    st2, v2, bits2 = _to_bits(w + np.uint64(1), q, neg, thi[k], tlo[k], tex[k],
                                              p10q)
                    if st2 != st or v2 != v or bits2 != bits:
                        return r, i
                if st == 1:
                    out[r, col] = v
                else:
                    out_bits[r, col] = bits
            col += 1
        if col != ncol:
            return r, i
        if i < end:
            i += 1  # past the newline
    return -1, i


@njit(cache=True)
def find_lines(buf, start, end, n):
    """(position after the n-th newline from ``start``, lines found) within buf[start:end];
    with fewer than n newlines, (end, newlines found)."""
    i = start
    k = 0
    while k < n:
        while i < end and buf[i] != 10:
            i += 1
        if i >= end:
            return end, k
        i += 1
        k += 1
    return i, k


@njit(cache=True)
def skip_lines(buf, start, end, n):
    """Like :func:`find_lines`, also returning the 0-based index of the first of those lines
    that starts with ``ITEM:`` (-1 if none)."""
    i = start
    k = 0
    item = -1
    while k < n:
        if (item < 0 and i + 5 <= end and buf[i] == 73 and buf[i + 1] == 84
                and buf[i + 2] == 69 and buf[i + 3] == 77 and buf[i + 4] == 58):
            item = k
        while i < end and buf[i] != 10:
            i += 1
        if i >= end:
            return end, k, item
        i += 1
        k += 1
    return i, k, item


class BlockLines:
    """Lines of a binary stream read in large blocks: ``readline()`` for header lines and
    ``span(n)`` for the next n lines as one contiguous byte range (for the kernels above).

    A last line without a newline at the end of the stream counts as a line, as in Python's
    line iteration. ``tell()`` is the stream offset of the next unread byte (``base`` is the
    offset the stream was at when handed over). Read errors propagate to the caller.
    """

    def __init__(self, fh, base: int = 0, block: int = 1 << 22) -> None:
        self.fh = fh
        self.block = int(block)
        self.buf = b""
        self.arr = np.frombuffer(self.buf, dtype=np.uint8)
        self.pos = 0
        self.base = int(base)
        self.eof = False
        self._table: np.ndarray | None = None
        self._line_bytes = 128  # bytes per atom line expected (learnt from the last block)

    def tell(self) -> int:
        return self.base + self.pos

    def _fill(self) -> bool:
        """Append the next block (at least as large as what is left unread); False at the end."""
        if self.eof:
            return False
        rest = self.buf[self.pos:]
        data = self.fh.read(max(self.block, len(rest)))
        if not data:
            self.eof = True
            return False
        self.base += self.pos
        self.buf = rest + data if rest else data
        self.pos = 0
        self.arr = np.frombuffer(self.buf, dtype=np.uint8)
        return True

    def readline(self) -> bytes:
        """The next line with its newline (b"" at the end)."""
        while True:
            i = self.buf.find(b"\n", self.pos)
            if i >= 0:
                line = self.buf[self.pos:i + 1]
                self.pos = i + 1
                return line
            if not self._fill():
                line = self.buf[self.pos:]
                self.pos = len(self.buf)
                return line

    def skip_block(self, n: int) -> tuple[int, int] | None:
        """Consume the next n lines where they are all there, each ending with a newline and
        none starting with ``I`` (so none with ``ITEM:``), found with numpy's vectorised byte
        compares (what indexing a file for several workers needs); None, nothing consumed,
        otherwise (then :meth:`span` finds and words the problem)."""
        per_line = self._line_bytes
        while True:
            avail = len(self.buf) - self.pos
            look = min(avail, per_line * n + 4096)
            nl = np.flatnonzero(self.arr[self.pos:self.pos + look] == 10)
            if nl.size >= n:
                break
            if look < avail:
                per_line *= 2
                continue
            if not self._fill():
                return None
        start = self.pos
        if n and (self.arr[start] == 73 or np.any(self.arr[start + 1 + nl[:n - 1]] == 73)):
            return None
        end = start + int(nl[n - 1]) + 1 if n else start
        if n:
            self._line_bytes = max(16, (end - start) // n + 8)
        self.pos = end
        return start, end

    def span(self, n: int) -> tuple[int, int, int, int]:
        """Consume up to n lines: (start, end, lines, first ITEM: line) with the lines in
        ``self.buf[start:end]`` / ``self.arr[start:end]`` (valid until the next call);
        fewer than n lines only at the end of the stream; the last value is the 0-based
        index of the first line starting with ``ITEM:``, or -1."""
        while True:
            end, k, item = skip_lines(self.arr, self.pos, len(self.buf), n)
            if k == n or not self._fill():
                break
        if k < n and end < len(self.buf):  # a last line without its newline
            if item < 0 and self.buf.startswith(b"ITEM:", end):
                item = k
            k += 1
            end = len(self.buf)
        start = self.pos
        self.pos = end
        return start, end, k, item

    def table(self, n: int, ncol: int, used: np.ndarray) -> tuple[np.ndarray | None, int]:
        """Parse the next n lines with :func:`parse_rows` (reading more blocks as needed):
        (table, n) with the lines consumed, or (None, 0) with nothing consumed where the
        compiled route hands over. The table is kept and refilled by the next call: the
        caller copies what it keeps (no fresh pages frame after frame)."""
        table = self._table
        if table is None or table.shape != (n, ncol):
            table = self._table = np.empty((n, ncol))
        table.fill(np.nan)
        bits = table.view(np.uint64)
        thi, tlo, tex = POW5
        while True:
            code, end = parse_rows(self.arr, self.pos, len(self.buf), n, ncol, used, table,
                                   bits, thi, tlo, tex, P10, self.eof)
            if code != -2:
                break
            if not self._fill():  # the end of the stream: the last line may lack its newline
                continue
        if code != -1:
            return None, 0
        self.pos = end
        return table, n

    def lines(self, start: int, end: int, limit: int | None = None) -> list[bytes]:
        """The lines of ``buf[start:end]`` without their newlines (the first ``limit``)."""
        if limit is not None:
            end, _ = find_lines(self.arr, start, end, limit)
        part = self.buf[start:end]
        if not part:
            return []
        out = part.split(b"\n")
        if part.endswith(b"\n"):
            out.pop()
        return out
