"""
CAN and CANopen backend speed: lockstep cycles/s over the virtual bus with the simulated device.

Usage: ``python bench/bench_can.py [--cycles 4000] [--repeat 5] [--realtime-s 2]``. Each cycle
is one ``read()`` + ``write_command()`` of the backend, as the driver ticks it: for the CAN
backend a command frame encoded with cantools, sent on python-can's ``virtual`` bus, decoded by
the simulated module in its thread, one plant period, the feedback frame encoded, sent back and
decoded; for the CANopen backend RPDO1 + SYNC out, the simulated CiA 402 drive (canopen
LocalNode) applying them at the SYNC, one plant period, TPDO1 back. The same loop over the
``sim`` backend gives the baseline; the difference per cycle is what each path adds. The three
run interleaved in every repeat (the same load); figures are medians over repeats, with the
CPU time per cycle of the whole process (all threads). Also printed: the codecs alone (DBC
frames with cantools; the PDOs through canopen's ``PdoVariable.raw`` against the ``struct``
layout the backend uses), the per-cycle latency distribution (p50/p99/max), and the CANopen
backend in realtime at 1 and 2 kHz (SYNC from the driver's cycle on absolute deadlines) for
``--realtime-s`` each: late cycles, reads without an answer, and a trip if one happened.
"""

import argparse
import statistics
import time
from typing import Dict, List, Tuple

from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import BackendError
from friction_drive_axis.hardware.can.backend import CanBackend
from friction_drive_axis.hardware.can.codec import AxisIoCodec
from friction_drive_axis.hardware.can.crc import crc8_sae_j1850
from friction_drive_axis.hardware.cia402 import pdo_layout
from friction_drive_axis.hardware.cia402.backend import CanopenBackend
from friction_drive_axis.hardware.sim_backend import SimBackend

KINDS = ('sim', 'can', 'canopen')
BACKENDS = {'sim': SimBackend, 'can': CanBackend, 'canopen': CanopenBackend}
#: the CANopen target of config/axis_canopen_sim.yaml: one code of the 16-bit DAC model
FINE = {'canopen.target': 'manufacturer', 'canopen.target_index': 0x2000,
        'canopen.target_type': 'int32', 'canopen.target_unit_a': 3.0 / 32768}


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


def driver_config(kind: str, channel: str, **values) -> DriverConfig:
    """Return the driver section of a ``kind`` backend on ``channel``."""
    flat = {'backend': kind, 'can.channel': channel, 'canopen.channel': channel, **FINE}
    flat.update(values)
    return from_flat(DriverConfig, flat)


def run(kind: str, cycles: int, channel: str) -> Tuple[List[float], float]:
    """Open a fresh backend of ``kind``, enable it and time its cycles; also CPU per cycle."""
    with BACKENDS[kind](SharedConfig(), driver_config(kind, channel)) as backend:
        backend.enable()
        cycle_times(backend, 200)   # warm-up
        cpu0 = time.process_time()
        times = cycle_times(backend, cycles)
        return times, (time.process_time() - cpu0) / cycles


def pdo_codec_us(n: int = 20000) -> Dict[str, float]:
    """Return one RPDO encode + TPDO decode [us]: canopen's ``.raw``, and the struct layout."""
    with CanopenBackend(SharedConfig(), driver_config('canopen', 'bench-pdo')) as backend:
        rpdo, tpdo = backend.link.node.rpdo[1], backend.link.node.tpdo[1]
        rx, tx = pdo_layout.layout(rpdo), pdo_layout.layout(tpdo)
        tpdo.data = bytearray(tx.pack(0x1237, 123456, -12))
        cw, target = rpdo[0], rpdo[1]
        variables = list(tpdo)
        t0 = time.perf_counter()
        for k in range(n):
            cw.raw = 0x000F
            target.raw = k
            [v.raw for v in variables]
        library = (time.perf_counter() - t0) / n * 1e6
        data = bytes(tpdo.data)
        t0 = time.perf_counter()
        for k in range(n):
            rx.pack(0x000F, k)
            tx.unpack(data)
        ours = (time.perf_counter() - t0) / n * 1e6
    return {'canopen PdoVariable.raw': library, 'struct layout': ours}


def realtime_canopen(seconds: float, rate_hz: float = 1000.0) -> Dict[str, float]:
    """Run the CANopen backend in realtime: a cycle per period on absolute deadlines."""
    shared = SharedConfig(clock_mode='realtime', rate_hz=rate_hz)
    driver = driver_config('canopen', f'bench-rt-{rate_hz:g}', watchdog_timeout_s=1.0,
                           **{'canopen.min_cycle_s': 1.0 / rate_hz})
    period = shared.dt_s
    cycles = int(seconds * rate_hz)
    late = stale = 0
    with CanopenBackend(shared, driver) as backend:
        backend.enable()
        deadline = time.monotonic()
        for k in range(cycles):
            deadline += period
            try:
                backend.read()
            except BackendError:
                stale += 1
            now = time.monotonic()
            backend.feed_watchdog(now)
            backend.write_command(0.3 * ((k * 7) % 11 - 5), now)
            rest = deadline - time.monotonic()
            if rest > 0.0:
                time.sleep(rest)
            else:
                late += 1
        fault = backend.fault or '-'
        timeouts = backend.counters['canopen_feedback_timeouts']
    return {'cycles': cycles, 'late': late, 'stale reads': stale, 'timeouts': timeouts,
            'fault': fault}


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
    parser.add_argument('--realtime-s', type=float, default=2.0,
                        help='seconds of CANopen realtime at 1 and 2 kHz each (0: skip)')
    args = parser.parse_args(argv)
    with open('/proc/loadavg', encoding='ascii') as f:
        print(f'loadavg before: {f.read().strip()}')
    rates: Dict[str, List[float]] = {kind: [] for kind in KINDS}
    samples: Dict[str, List[float]] = {kind: [] for kind in KINDS}
    cpus: Dict[str, List[float]] = {kind: [] for kind in KINDS}
    for r in range(args.repeat):
        for kind in KINDS:
            times, cpu = run(kind, args.cycles, f'bench-{kind}-{r}')
            rates[kind].append(len(times) / sum(times))
            samples[kind].extend(times)
            cpus[kind].append(cpu)
    rate = {kind: statistics.median(rates[kind]) for kind in KINDS}
    print(f'lockstep cycles/s, sim backend:                   {rate["sim"]:10.0f}')
    for kind, what in (('can', 'can backend (DBC, virtual bus)'),
                       ('canopen', 'canopen backend (CiA 402, virtual bus)')):
        print(f'lockstep cycles/s, {what + ":":38s}{rate[kind]:10.0f}'
              f'   ({rate[kind] / 2000.0:.1f}x the 2 kHz servo rate; runs '
              f'{[round(x) for x in rates[kind]]})')
    for kind in ('can', 'canopen'):
        added_us = (1.0 / rate[kind] - 1.0 / rate['sim']) * 1e6
        p50_us = (quantile(samples[kind], 0.5) - quantile(samples['sim'], 0.5)) * 1e6
        print(f'added latency per cycle ({kind} - sim): mean {added_us:7.1f} us, '
              f'p50 {p50_us:7.1f} us')
    for kind in KINDS:
        t = samples[kind]
        print(f'{kind:8s} cycle p50 / p99 / max [us]: {quantile(t, 0.5) * 1e6:7.1f} / '
              f'{quantile(t, 0.99) * 1e6:7.1f} / {max(t) * 1e6:8.1f};  CPU per cycle '
              f'(all threads) {statistics.median(cpus[kind]) * 1e6:6.1f} us')
    print(f'DBC codec alone (command + feedback, encode + decode): {codec_us():.1f} us')
    print('PDO codec (RPDO1 encode + TPDO1 decode): ' + ', '.join(
        f'{k} {v:.2f} us' for k, v in pdo_codec_us().items()))
    ours, theirs = crc_us()
    print(f'CRC-8 SAE J1850 of one frame: {ours:.2f} us (table), {theirs:.2f} us (crccheck), '
          f'{theirs / ours:.1f}x')
    for rate_hz in (1000.0, 2000.0) if args.realtime_s > 0.0 else ():
        result = realtime_canopen(args.realtime_s, rate_hz)
        print(f'canopen realtime {rate_hz / 1e3:g} kHz for {args.realtime_s:g} s: ' + ', '.join(
            f'{k} {v}' for k, v in result.items()))
    with open('/proc/loadavg', encoding='ascii') as f:
        print(f'loadavg after: {f.read().strip()}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
