"""Bit-string genomes: decoding to a linear grid (plain binary or Gray), encoding, hex keys.

Layout
------
A genome is a 1-D ``uint8`` array of 0/1 of length ``n_genes * bits``: the genes in order, each
gene's bits most significant first. A population is a 2-D array, one genome per row.

Each gene's stored bit string is read as an integer k in 0 .. 2**bits - 1, directly
(``coding="binary"``) or as a reflected Gray code (``coding="gray"``: neighbouring k differ in
one stored bit), and mapped linearly onto [lo, hi]::

    T = lo + (hi - lo) * (k / (2**bits - 1))      # grid step (hi - lo) / (2**bits - 1)

so k = 0 gives lo and k = 2**bits - 1 gives lo + (hi - lo) exactly.

Hex form
--------
``genome_hex`` writes the *stored* bits (not the decoded integers), gene 1 first, MSB first,
padded with zero bits at the END to a multiple of 4, as ceil(n_genes * bits / 4) lower-case hex
digits. For 16-bit genes that is 4 digits per gene (24 digits for 6 genes), and in plain binary
the digits are the gene integers themselves. The same string is the memo key (``genome_key``).
"""

import numpy as np

CODINGS = ("binary", "gray")
MAX_BITS = 32


def check_bits(bits):
    """Return ``bits`` as an int, or raise ValueError unless it is an integer in 1..32."""
    if isinstance(bits, (bool, np.bool_)) or not isinstance(bits, (int, np.integer)):
        raise ValueError(f"bits must be an integer in 1..{MAX_BITS}, got {bits!r}")
    if not 1 <= int(bits) <= MAX_BITS:
        raise ValueError(f"bits must be an integer in 1..{MAX_BITS}, got {bits}")
    return int(bits)


def check_coding(coding):
    """Return ``coding``, or raise ValueError unless it is "binary" or "gray"."""
    if coding not in CODINGS:
        raise ValueError(f"coding must be one of {CODINGS}, got {coding!r}")
    return coding


def _gene_view(genomes, bits):
    """Return the genomes reshaped to (..., n_genes, bits), checking length and 0/1 values."""
    g = np.asarray(genomes)
    if g.ndim == 0 or g.shape[-1] == 0 or g.shape[-1] % bits:
        raise ValueError(f"genome length must be a positive multiple of bits={bits}, got shape {g.shape}")
    if g.dtype != np.uint8:
        if not np.all((g == 0) | (g == 1)):
            raise ValueError("genome bits must be 0 or 1")
        g = g.astype(np.uint8)
    elif g.size and g.max() > 1:
        raise ValueError("genome bits must be 0 or 1")
    return g.reshape(g.shape[:-1] + (g.shape[-1] // bits, bits))


def _bounds(lower, upper, n_genes):
    """Return lower and upper as float arrays of length n_genes, checking lo < hi."""
    lo = np.broadcast_to(np.asarray(lower, dtype=np.float64), (n_genes,))
    hi = np.broadcast_to(np.asarray(upper, dtype=np.float64), (n_genes,))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError(f"bounds must be finite with lower < upper, got lower={lo}, upper={hi}")
    return lo, hi


def gene_integers(genomes, bits, coding):
    """Return each gene's integer k (int64 array of shape (..., n_genes))."""
    bits = check_bits(bits)
    check_coding(coding)
    g = _gene_view(genomes, bits)
    if coding == "gray":
        g = np.bitwise_xor.accumulate(g, axis=-1)
    weights = 2.0 ** np.arange(bits - 1, -1, -1)
    return (g @ weights).astype(np.int64)


def integers_to_genomes(k, bits, coding):
    """Return the stored bits (uint8, shape (..., n_genes * bits)) of gene integers k."""
    bits = check_bits(bits)
    check_coding(coding)
    k = np.asarray(k, dtype=np.int64)
    if k.size and (k.min() < 0 or k.max() > 2**bits - 1):
        raise ValueError(f"gene integers must be in 0..{2**bits - 1}")
    if coding == "gray":
        k = k ^ (k >> 1)
    shifts = np.arange(bits - 1, -1, -1, dtype=np.int64)
    out = ((k[..., None] >> shifts) & 1).astype(np.uint8)
    return out.reshape(k.shape[:-1] + (k.shape[-1] * bits,))


def grid_step(lower, upper, bits):
    """Return the grid spacing (hi - lo) / (2**bits - 1) per gene."""
    bits = check_bits(bits)
    return (np.asarray(upper, dtype=np.float64) - np.asarray(lower, dtype=np.float64)) / (2**bits - 1)


def integers_to_values(k, lower, upper, bits):
    """Return the grid values T = lo + (hi - lo) * (k / (2**bits - 1)) of gene integers k."""
    bits = check_bits(bits)
    k = np.asarray(k)
    lo, hi = _bounds(lower, upper, k.shape[-1])
    return lo + (hi - lo) * (k / float(2**bits - 1))


def decode(genomes, lower, upper, bits, coding):
    """Return the gene values (float64, shape (..., n_genes)) of one genome or a population."""
    return integers_to_values(gene_integers(genomes, bits, coding), lower, upper, bits)


def encode(values, lower, upper, bits, coding):
    """Return the genome(s) whose decoded values are nearest to ``values`` (clipped to the bounds)."""
    bits = check_bits(bits)
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 0:
        v = v[None]
    lo, hi = _bounds(lower, upper, v.shape[-1])
    kmax = 2**bits - 1
    k = np.clip(np.rint((v - lo) / (hi - lo) * kmax), 0, kmax).astype(np.int64)
    return integers_to_genomes(k, bits, coding)


def genome_key(genome):
    """Return the hex string of a genome's stored bits (the memo key; see ``genome_hex``)."""
    g = np.asarray(genome, dtype=np.uint8)
    return np.packbits(g).tobytes().hex()[: -(-g.size // 4)]


def genome_keys(genomes):
    """Return the list of hex keys of a 2-D population, one per row."""
    g = np.asarray(genomes, dtype=np.uint8)
    n_digits = -(-g.shape[1] // 4)
    packed = np.packbits(g, axis=1)
    digits = packed.tobytes().hex()            # one conversion for the population; each row is 2 * width digits
    width = 2 * packed.shape[1]
    return [digits[i:i + n_digits] for i in range(0, width * len(packed), width)]


def genome_hex(genome, bits, n_genes):
    """Return ceil(n_genes * bits / 4) lower-case hex digits of the stored bits, zero-padded at the end."""
    bits = check_bits(bits)
    g = np.asarray(genome)
    if g.shape != (n_genes * bits,):
        raise ValueError(f"genome must have shape ({n_genes * bits},), got {g.shape}")
    _gene_view(g, bits)
    return genome_key(g)


def genome_from_hex(text, bits, n_genes):
    """Return the genome (uint8 bits) written by ``genome_hex``."""
    bits = check_bits(bits)
    n_bits = n_genes * bits
    n_digits = -(-n_bits // 4)
    if not isinstance(text, str) or len(text) != n_digits:
        raise ValueError(f"genome hex must be a string of {n_digits} digits, got {text!r}")
    try:
        raw = bytes.fromhex(text + "0" * (len(text) % 2))
    except ValueError:
        raise ValueError(f"genome hex has a non-hex digit: {text!r}") from None
    allbits = np.unpackbits(np.frombuffer(raw, dtype=np.uint8))
    if allbits[n_bits : 4 * n_digits].any():
        raise ValueError(f"genome hex {text!r} has non-zero padding bits")
    return allbits[:n_bits].copy()
