"""
CAN backend speed: lockstep cycles/s over the virtual bus with the simulated I/O module.

Usage: ``python bench/bench_can.py [--cycles 4000] [--repeat 5]``. Each cycle is one
``read()`` + ``write_command()`` of the backend, as the driver ticks it: for the CAN backend a
command frame encoded with cantools, sent on python-can's ``virtual`` bus, decoded by the
simulated module in its thread, one plant period, the feedback frame encoded, sent back and
decoded. The same loop over the ``sim`` backend gives the baseline; the difference per cycle
is what the CAN path adds. Figures are medians over repeats. Also printed: the codec alone
(encode + decode of both frames) and the per-cycle latency distribution (p50/p99/max).
"""

import argparse
import statistics
import time
from typing import List

from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.hardware.can.backend import CanBackend
from friction_drive_axis.hardware.can.codec import AxisIoCodec
from friction_drive_axis.hardware.can.crc import crc8_sae_j1850
from friction_drive_axis.hardware.sim_backend import SimBackend


def cycle_times(backend, cycles: int) -> List[float]:
    """Run ``cycles`` lockstep cycles; return each cycle's wall time [s]."""
    forces = [0.3 * ((k * 7) % 11 - 5) for k in range(1000)]
    out = [0.0] * cycles
    clock = time.perf_counter
    read, write = backend.read, backend.write_command
    for k in range(cycles):
        t0 = clock()
        read()
        write(forces[k % 1000], 0.0)
        out[k] = clock() - t0
    return out


def run(kind: str, cycles: int, channel: str) -> List[float]:
    """Open a fresh backend of ``kind``, enable it and time its cycles."""
    shared = SharedConfig()
    driver = from_flat(DriverConfig, {'backend': kind, 'can.channel': channel})
    cls = CanBackend if kind == 'can' else SimBackend
    with cls(shared, driver) as backend:
        backend.enable()
        cycle_times(backend, 200)   # warm-up
        return cycle_times(backend, cycles)


def codec_us(n: int = 20000) -> float:
    """Return the time of one command encode+decode and one feedback encode+decode [us]."""
    codec = AxisIoCodec(SharedConfig(), DriverConfig().can)
    t0 = time.perf_counter()
    for k in range(n):
        codec.decode_command(codec.encode_command(k % 30000 - 15000, True, k))
        codec.decode_feedback(codec.encode_feedback(k * 3, k, True, (), (), k))
    return (time.perf_counter() - t0) / n * 1e6


def crc_us(n: int = 20000) -> tuple:
    """Return the CRC-8 of one 8-byte frame in us: ours (table) and crccheck's."""
    from crccheck.crc import Crc8SaeJ1850
    frame = bytes(range(8))
    out = []
    for fn in (crc8_sae_j1850, Crc8SaeJ1850.calc):
        start = time.perf_counter()
        for _ in range(n):
            fn(frame)
        out.append((time.perf_counter() - start) / n * 1e6)
    return tuple(out)


def quantile(values: List[float], q: float) -> float:
    """Return the q-quantile of ``values`` (nearest rank)."""
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def main(argv=None) -> int:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cycles', type=int, default=4000)
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args(argv)
    rates = {'sim': [], 'can': []}
    samples = {'sim': [], 'can': []}
    for r in range(args.repeat):
        for kind in ('sim', 'can'):
            times = run(kind, args.cycles, f'bench-{r}')
            rates[kind].append(len(times) / sum(times))
            samples[kind].extend(times)
    sim_rate = statistics.median(rates['sim'])
    can_rate = statistics.median(rates['can'])
    print(f'lockstep cycles/s, sim backend:               {sim_rate:10.0f}')
    print(f'lockstep cycles/s, can backend (virtual bus): {can_rate:10.0f}'
          f'   ({can_rate / 2000.0:.1f}x the 2 kHz servo rate)')
    added_us = (1.0 / can_rate - 1.0 / sim_rate) * 1e6
    print(f'added latency per cycle (can - sim, mean):    {added_us:10.1f} us')
    p50_us = (quantile(samples['can'], 0.5) - quantile(samples['sim'], 0.5)) * 1e6
    print(f'added latency per cycle (can - sim, p50):     {p50_us:10.1f} us')
    for kind in ('sim', 'can'):
        t = samples[kind]
        print(f'{kind} cycle p50 / p99 / max [us]:              '
              f'{quantile(t, 0.5) * 1e6:7.1f} / {quantile(t, 0.99) * 1e6:7.1f} / '
              f'{max(t) * 1e6:8.1f}')
    print(f'codec alone (command + feedback, encode + decode): {codec_us():.1f} us')
    ours, theirs = crc_us()
    print(f'CRC-8 SAE J1850 of one frame: {ours:.2f} us (table), {theirs:.2f} us (crccheck), '
          f'{theirs / ours:.1f}x')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
