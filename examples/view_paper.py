"""The papers' experiment in the browser: the Kinova j2n6s300 from q0 to the target, each method's path.

    python examples/view_paper.py                         # served on 127.0.0.1 until Ctrl-C
    python examples/view_paper.py --plane                 # with the plane constraint y = start's y
    python examples/view_paper.py --broken joint_3=1.3    # with joint_3 locked
    python examples/view_paper.py --html paper.html       # a file that plays offline

The same as `kinik view kinova_j2n6s300 --paper [...]`: the target (red), the straight
start-target line (green), and the travelled end-effector path of each method (blue,
a dot per iterate), the methods played one after the other.
Needs the viewer extra: pip install -e ".[viewer]".
"""

from __future__ import annotations

import argparse

from kinik.cli import view_command


def joint_value(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected JOINT=ANGLE (rad), e.g. joint_3=1.3, got {text!r}")
    return name, float(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plane", action="store_true", help="keep the end effector on the plane y = start's y")
    parser.add_argument("--broken", type=joint_value, action="append", default=[], metavar="JOINT=ANGLE",
                        help="lock a joint at an angle (rad); repeat for more")
    parser.add_argument("--html", metavar="FILE", help="write a self-contained HTML file instead of serving")
    args = parser.parse_args(argv)
    return view_command("kinova_j2n6s300", paper=True, broken=dict(args.broken) or None,
                        plane=args.plane, html=args.html)


if __name__ == "__main__":
    raise SystemExit(main())
