"""``python -m hardware.lms200``: info, scan, record and emulate for the SICK LMS 200.

    python -m hardware.lms200 info --port /dev/ttyUSB0
    python -m hardware.lms200 scan --port /dev/ttyUSB0 [--plot scan.png]
    python -m hardware.lms200 record --port /dev/ttyUSB0 --out run.clf [--count N]
    python -m hardware.lms200 emulate --scenario straight [--tcp 0 | --rfc2217 0] [--time-scale 1]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

from corridor_env.cli import (
    ArgumentParser,
    add_version,
    existing_file,
    non_negative_float,
    non_negative_int,
    run_cli,
    scenario_spec,
)

__all__ = ["main", "build_parser"]

PROG = "python -m hardware.lms200"


def _driver_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", required=True,
                        help="pyserial URL: /dev/ttyUSB0, socket://host:port, rfc2217://host:port")
    parser.add_argument("--baud", type=int, default=38400, choices=(9600, 19200, 38400, 500000))
    parser.add_argument("--angle", type=int, default=180, choices=(100, 180), help="degrees")
    parser.add_argument("--resolution", type=int, default=100, choices=(25, 50, 100),
                        help="1/100 degree")
    parser.add_argument("--units", default="cm", choices=("mm", "cm"),
                        help="range units: cm (80 m mode, the env's default) or mm (8 m mode); "
                             "default: %(default)s")
    parser.add_argument("--poll", action="store_true", help="poll with 30h instead of streaming")


def _open(args: argparse.Namespace, streaming: bool | None = None):
    from hardware.lms200.driver import LMS200

    return LMS200(args.port, baud=args.baud, angle=args.angle, resolution=args.resolution,
                  units=args.units, streaming=(not args.poll) if streaming is None else streaming)


def _info(args: argparse.Namespace) -> int:
    with _open(args, streaming=False) as lms:
        s = lms.status()
        print(f"type:        {lms.type_string}")
        print(f"software:    {s.software_version} (boot {s.boot_version})")
        print(f"status:      device {'OK' if s.device_status == 0 else f'error {s.device_status}'}, "
              f"status byte {s.status_byte:02X}h, laser {'on' if s.laser_on else 'off'}")
        print(f"mode:        operating {s.operating_mode:02X}h, measuring {s.measuring_mode:02X}h")
        print(f"variant:     {s.variant.angle} deg / {s.variant.resolution / 100:g} deg "
              f"({s.variant.n_values} values), units {s.units}")
        print(f"baud:        {s.baud} (permanent: {'yes' if s.permanent_baud else 'no'})")
    return 0


def _scan(args: argparse.Namespace) -> int:
    with _open(args) as lms:
        scan = lms.read_scan()
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        pts = scan.points()
        fig, ax = plt.subplots(figsize=(6, 6))
        ax.plot(pts[:, 1], pts[:, 0], ".", ms=3)
        ax.plot([0], [0], "r^")
        ax.set_xlabel("y [m] (left)")
        ax.set_ylabel("x [m] (forward)")
        ax.invert_xaxis()
        ax.set_aspect("equal")
        ax.set_title(f"LMS 200 scan, {scan.n_beams} beams")
        fig.savefig(args.plot, dpi=100)
        plt.close(fig)
        print(f"wrote {args.plot}")
        return 0
    print("# angle_deg range_m")
    for a, r in zip(scan.angles, scan.ranges, strict=True):
        print(f"{math.degrees(a):8.2f} {r:.3f}")
    return 0


def _record(args: argparse.Namespace) -> int:
    from corridor_env.geometry import Pose2D
    from hardware.logs import CarmenWriter

    n = 0
    with CarmenWriter(args.out, overwrite=args.overwrite) as out, _open(args) as lms:
        out.write_comment(f"recorded from {lms.type_string} on {args.port} at {lms.baud} Bd")
        try:
            for scan in lms.scans():
                out.write_laser(scan, Pose2D())  # no odometry on a bare sensor; flushed per line
                n += 1
                if args.count and n >= args.count:
                    break
        except KeyboardInterrupt:
            pass
        print(f"recorded {n} scans to {args.out} ({lms.stats.skipped_scans} skipped, "
              f"{lms.stats.crc_errors} CRC errors, {lms.stats.restarts} restarts)", file=sys.stderr)
    return 0


def _emulate(args: argparse.Namespace) -> int:
    import numpy as np

    from corridor_env.geometry import Pose2D
    from hardware.lms200.device import Faults
    from hardware.lms200.emulator import Emulator, EmulatorConfig, log_source, world_source

    if args.log:
        source = log_source(args.log)
    else:
        pose = Pose2D(*args.pose) if args.pose else None
        if pose is None:
            from corridor_env import scenarios

            pose = scenarios.load(args.scenario).start
        source = world_source(args.scenario, pose)
    faults = Faults(bit_error_rate=args.bit_errors, drop_rate=args.drops, cut_rate=args.cuts,
                    power_up=args.power_up)
    emu = Emulator(source, faults=faults, config=EmulatorConfig(time_scale=args.time_scale),
                   rng=np.random.default_rng(args.seed))
    with emu:
        if args.tcp is not None:
            url = emu.serve_tcp(args.tcp)
        elif args.rfc2217 is not None:
            url = emu.serve_rfc2217(args.rfc2217)
        else:
            url = emu.serve_pty()
        print(url, flush=True)
        try:
            end = time.monotonic() + args.duration if args.duration else math.inf
            while time.monotonic() < end:
                time.sleep(min(0.2, max(end - time.monotonic(), 0.0)))
        except KeyboardInterrupt:
            pass
        print(f"sent {emu.stats.scans_sent} scans", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m hardware.lms200``."""
    parser = ArgumentParser(prog=PROG, description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="print type, status, variant and baud")
    _driver_arguments(info)
    info.set_defaults(run=_info)
    scan = sub.add_parser("scan", help="print (or plot) one scan")
    _driver_arguments(scan)
    scan.add_argument("--plot", metavar="PNG", help="save a plot instead of printing")
    scan.set_defaults(run=_scan)
    rec = sub.add_parser("record", help="stream scans into a CARMEN log (Ctrl-C stops)")
    _driver_arguments(rec)
    rec.add_argument("--out", required=True, help="CARMEN log to write (.clf)")
    rec.add_argument("--count", type=non_negative_int, default=0, help="stop after N scans (0: until Ctrl-C)")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing file")
    rec.set_defaults(run=_record)
    emu = sub.add_parser("emulate", help="serve an emulated LMS 200 on a pty or TCP port")
    src = emu.add_mutually_exclusive_group()
    src.add_argument("--scenario", default="straight", type=scenario_spec,
                     help="scenario name or TOML path")
    src.add_argument("--log", type=existing_file, help="CARMEN log to replay instead of a scenario")
    emu.add_argument("--pose", type=float, nargs=3, metavar=("X", "Y", "THETA"),
                     help="sensor pose in the scenario [m, m, rad] (default: its start)")
    line = emu.add_mutually_exclusive_group()
    line.add_argument("--tcp", type=int, metavar="PORT",
                      help="serve raw TCP on 127.0.0.1:PORT (0: any free port) instead of a pty")
    line.add_argument("--rfc2217", type=int, metavar="PORT",
                      help="serve RFC 2217 on 127.0.0.1:PORT (0: any free port), baud tracked")
    emu.add_argument("--time-scale", type=float, default=1.0,
                     help="device seconds per wall second (1: real baud pacing)")
    emu.add_argument("--duration", type=non_negative_float, default=0.0, help="seconds to serve (0: until Ctrl-C)")
    emu.add_argument("--bit-errors", type=float, default=0.0, help="bit-error chance per byte")
    emu.add_argument("--drops", type=float, default=0.0, help="chance per byte of being lost")
    emu.add_argument("--cuts", type=float, default=0.0, help="chance per scan of being cut")
    emu.add_argument("--power-up", action="store_true", help="greet with the 90h power-up telegram")
    emu.add_argument("--seed", type=int, default=0, help="seed of the fault draws")
    emu.set_defaults(run=_emulate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status: 2 with one line for a user's mistake
    (bad option, missing file, existing output), 1 with one line for a device error."""
    args = build_parser().parse_args(argv)
    from hardware.lms200.driver import LMS200Error

    def run() -> int:
        try:
            return args.run(args)
        except LMS200Error as err:
            print(f"{PROG} {args.command}: error: {err}", file=sys.stderr)
            return 1

    return run_cli(f"{PROG} {args.command}", run)


if __name__ == "__main__":
    sys.exit(main())
