"""Samples of one MCAP channel gathered from successive messages into blocks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.io.base import Block


@dataclass
class BatchRows:
    """Batches of one topic in one window of a read, in arrival order, as columns.

    Attributes
    ----------
    t0 : numpy.ndarray of int64
        First-sample time of each batch, ns.
    rate : numpy.ndarray of float64
        Sample rate of each batch, Hz.
    arrays : dict
        Field name -> the batches' samples, one float64 array (protobuf) or
        list of floats (JSON) per batch.
    sizes : dict
        Field name -> int64 array of the batches' sample counts.
    """

    t0: np.ndarray
    rate: np.ndarray
    arrays: dict[str, list]
    sizes: dict[str, np.ndarray]


_OFFSETS: dict[tuple[int, float], np.ndarray] = {}


def _offsets(n: int, rate: float) -> np.ndarray:
    """Sample time offsets of a block, ns: ``rint(arange(n) * 1e9 / rate)`` (read-only, cached).

    Blocks of a run mostly share their size and rate: the offsets are made once.
    """
    got = _OFFSETS.get((n, rate))
    if got is None:
        got = np.rint(np.arange(n) * (1e9 / rate)).astype(np.int64)
        got.flags.writeable = False
        if len(_OFFSETS) >= 64:  # a handful of sizes and rates per run: keep it small
            _OFFSETS.clear()
        _OFFSETS[(n, rate)] = got
    return got


def continues(t0_ns, start_ns: int, rate_hz: float, n_before):
    """Whether batches at ``t0_ns`` continue samples from ``start_ns`` at ``rate_hz``.

    The one contiguity rule of the MCAP reader, for one batch (Python numbers)
    or many (numpy arrays) alike: within a quarter of a sample interval of
    where the ``n_before`` samples gathered before it end. Batches of another
    rate never continue (the callers check the rate first).
    """
    expected = float(start_ns) + n_before * 1e9 / rate_hz
    return abs(t0_ns - expected) <= 0.25e9 / rate_hz


class Pending:
    """Samples of one channel gathered from successive messages into one block.

    Contiguous array batches (each starting where the previous one ended) are
    joined into one block, so the per-block work downstream is paid once per
    block rather than once per message. Values arrive checked
    (:mod:`pipeline.io.mcap.fields`): JSON arrays as lists of floats (extending
    a list is cheapest), protobuf and CDR sequences as float64 arrays.

    Parameters
    ----------
    t0, rate : int and float, optional
        First sample time (ns) and rate (Hz) of a batch channel; None for a
        scalar channel, whose sample times are gathered one by one.
    """

    __slots__ = ("t0", "rate", "vals", "arrays", "n", "times")

    def __init__(self, t0: int | None = None, rate: float | None = None) -> None:
        self.t0 = t0
        self.rate = rate
        self.vals: list[float] = []
        self.arrays: list[np.ndarray] = []
        self.n = 0
        self.times: list[int] = []

    def follows(self, t0: int, rate: float) -> bool:
        """True when a batch at ``t0`` (ns) and ``rate`` (Hz) continues the gathered samples.

        Within a quarter of a sample interval of where the gathered samples end.
        """
        if self.rate is None:
            return False
        return rate == self.rate and bool(continues(t0, self.t0, self.rate, self.n))

    def add_batch(self, values: list[float] | np.ndarray) -> None:
        if isinstance(values, list) and not self.arrays:
            self.vals.extend(values)
            self.n += len(values)
        else:
            if self.vals:  # keep arrival order if a channel ever mixes the two kinds
                self.arrays.append(np.asarray(self.vals, dtype=np.float64))
                self.vals = []
            arr = np.asarray(values, dtype=np.float64)
            self.arrays.append(arr)
            self.n += arr.size

    def add_batches(self, batches: list, n: int) -> None:
        """Successive batches of ``n`` samples in all, as :meth:`add_batch` one by one adds them."""
        if not batches:
            return
        if isinstance(batches[0], np.ndarray) and not self.vals:
            self.arrays.extend(batches)  # float64 already: add_batch's asarray is a no-op
            self.n += n
        elif isinstance(batches[0], list):  # typed JSON: floats, straight into one array
            from itertools import chain

            if self.vals:  # keep arrival order, as add_batch does
                self.arrays.append(np.asarray(self.vals, dtype=np.float64))
                self.vals = []
            self.arrays.append(np.fromiter(chain.from_iterable(batches), np.float64, n))
            self.n += n
        else:
            for b in batches:
                self.add_batch(b)

    def add_scalar(self, t_ns: int, value: float) -> None:
        self.times.append(t_ns)
        self.vals.append(value)
        self.n += 1

    def block(self, name: str, to_si: float) -> Block:
        """The gathered samples as a block, times ``to_si`` (SI units); empties the buffer."""
        if self.arrays:
            if self.vals:
                self.arrays.append(np.asarray(self.vals, dtype=np.float64))
            vals = np.concatenate(self.arrays)  # a copy: wire arrays are read-only views
        else:
            vals = np.asarray(self.vals, dtype=np.float64)
        if to_si != 1.0:
            vals = vals * to_si
        if self.rate is not None:
            t = self.t0 + _offsets(vals.size, self.rate)
            blk = Block(name, t, vals, self.rate)
            self.t0 = self.t0 + int(round(vals.size * 1e9 / self.rate))
        else:
            blk = Block(name, np.asarray(self.times, dtype=np.int64), vals)
        self.vals, self.arrays, self.times, self.n = [], [], [], 0
        return blk
