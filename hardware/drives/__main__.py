"""``python -m hardware.drives info|spin|stop --can INTERFACE:CHANNEL``: look at, turn and
stop the robot's two CiA 402 drives.

``info`` reads each drive's identity, state, mode, error and encoder by SDO (nothing
moves); ``spin`` enables both and turns the wheels at ``--speed`` [m/s] for
``--seconds`` (Ctrl-C stops them at once), printing the wheel odometry; ``stop`` quick-stops
and disables both. Exit status 0 when done, 1 when a drive or the bus failed, 2 on bad
input; every error is one line naming the problem.
"""

from __future__ import annotations

import sys
import time

from corridor_env.cli import ArgumentParser, add_version
from hardware.drives.bus import INTERFACES, open_network
from hardware.drives.cia402 import OD, Command, error_meaning, state_of
from hardware.drives.config import DrivesConfig, DriveSpec
from hardware.drives.drive import Drive, DriveError
from hardware.drives.pair import DriveFault, DrivePair

__all__ = ["build_parser", "main"]


def build_parser() -> ArgumentParser:
    """The command line."""
    p = ArgumentParser(prog="python -m hardware.drives",
                       description="The robot's CiA 402 wheel drives over CANopen.")
    add_version(p)
    sub = p.add_subparsers(dest="command", required=True)
    for name, text in (("info", "identity, state, errors and encoders of both drives"),
                       ("spin", "enable both drives and turn the wheels for a while"),
                       ("stop", "quick stop and disable both drives")):
        c = sub.add_parser(name, help=text, description=text)
        c.add_argument("--can", required=True, metavar="INTERFACE:CHANNEL",
                       help=f"python-can interface ({', '.join(INTERFACES)}) and channel, "
                            "e.g. socketcan:can0, pcan:PCAN_USBBUS1, slcan:/dev/ttyACM0")
        c.add_argument("--bitrate", type=int, default=1_000_000, help="bit/s (default 1 Mbit/s)")
        c.add_argument("--left-node", type=int, default=1, help="left drive's node id")
        c.add_argument("--right-node", type=int, default=2, help="right drive's node id")
        if name == "spin":
            c.add_argument("--speed", type=float, default=0.1, help="wheel speed [m/s]")
            c.add_argument("--seconds", type=float, default=2.0, help="how long [s]")
    return p


def _info(drive: Drive) -> list[str]:
    ident = [int(drive.read(OD.IDENTITY, k)) for k in (1, 2, 3, 4)]
    status = int(drive.read(OD.STATUSWORD))
    code = int(drive.read(OD.ERROR_CODE))
    try:
        name = str(drive.read(OD.DEVICE_NAME))
    except DriveError:
        name = "-"
    return [
        f"{drive.label}: {name}",
        f"  vendor 0x{ident[0]:08X} product 0x{ident[1]:08X} revision 0x{ident[2]:08X} "
        f"serial {ident[3]}",
        f"  device type 0x{int(drive.read(OD.DEVICE_TYPE)):08X}, state '{state_of(status).value}' "
        f"(statusword 0x{status:04X}), mode {int(drive.read(OD.MODES_OF_OPERATION_DISPLAY))}",
        f"  error register 0x{int(drive.read(OD.ERROR_REGISTER)):02X}, error 0x{code:04X}: "
        f"{error_meaning(code)}",
        f"  position {int(drive.read(OD.POSITION_ACTUAL))} counts, velocity "
        f"{int(drive.read(OD.VELOCITY_ACTUAL))} units",
    ]


def _spin(pair: DrivePair, speed: float, seconds: float) -> None:
    pair.start()
    period = pair.config.control_period_s
    end = time.monotonic() + seconds
    next_print = 0.0
    while (now := time.monotonic()) < end:
        pair.command(speed, speed)
        wheels = pair.sync()
        if now >= next_print:
            next_print = now + 0.5
            o = wheels.odometry
            print(f"wheels {wheels.speeds[0]:+.3f} {wheels.speeds[1]:+.3f} m/s, odometry "
                  f"x {o.x:+.3f} m y {o.y:+.3f} m theta {o.theta:+.3f} rad, "
                  f"CAN {1e3 * wheels.can_s:.1f} ms")
        time.sleep(max(0.0, period - (time.monotonic() - now)))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = DrivesConfig(left=DriveSpec(args.left_node, "left"),
                              right=DriveSpec(args.right_node, "right", invert=True))
        if args.command == "spin" and not (abs(args.speed) <= config.max_wheel_speed
                                           and args.seconds > 0):
            raise ValueError(f"--speed must be within +/-{config.max_wheel_speed} m/s and "
                             "--seconds > 0")
        network = open_network(args.can, args.bitrate)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except ConnectionError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    pair = DrivePair(network, config, bus=args.can)
    try:
        if args.command == "info":
            for drive in pair.drives:
                print("\n".join(_info(drive)))
        elif args.command == "spin":
            try:
                _spin(pair, args.speed, args.seconds)
            except KeyboardInterrupt:
                print("Ctrl-C: drives stopped")
        else:
            for drive in pair.drives:
                drive.write(OD.CONTROLWORD, int(Command.QUICK_STOP))
                drive.write(OD.CONTROLWORD, int(Command.DISABLE_VOLTAGE))
                print(f"{drive.label}: {drive.state().value}")
    except (DriveError, DriveFault) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    finally:
        if args.command == "spin":
            pair.close()
        network.disconnect()
    return 0


if __name__ == "__main__":
    sys.exit(main())
