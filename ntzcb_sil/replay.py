"""``ntzcb-sil replay BAG``: republish a bag (``ros2 bag play``-like), or replay its sensors into a controller.

Playback (see :mod:`ntzcb_sil.player`)::

    ntzcb-sil replay BAG [--rate R] [--loop] [--start S] [--end S] [--topics T ...]
                         [--clock [HZ]] [--remap FROM:=TO ...] [--wait-subscribers N] [--delay S]

Controller in the loop (see :mod:`ntzcb_sil.controller_replay`)::

    ntzcb-sil replay BAG --controller [--set controller.kp=3.0 ...] [--pure] --bag OUT

Exit codes: 0 done, 1 interrupted or failed, 2 bad arguments or unreadable bag.
"""

from __future__ import annotations

import argparse
import signal
from pathlib import Path
from typing import Any

from .bagread import UnfinishedBagError


def _play(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from ntzcb_sim_node.ros_env import apply_ros_env_defaults

    from .player import BagPlayer, PlayOptions, parse_remap

    opts = PlayOptions(rate=args.rate, loops=0 if args.loop else 1, start=args.start, end=args.end,
                       topics=args.topics or None, remap=parse_remap(args.remap), clock_hz=args.clock or 0.0,
                       wait_subscribers=args.wait_subscribers, delay=args.delay)
    apply_ros_env_defaults()
    ctx = Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    old = {s: signal.signal(s, lambda n, _f: stop.append(n)) for s in (signal.SIGINT, signal.SIGTERM)}
    player: BagPlayer | None = None
    try:
        player = BagPlayer(args.bag, opts, ctx)
        for topic, why in player.skipped.items():
            print(f"  skipping {topic}: {why}")
        names = ", ".join(f"{t}->{opts.remap[t]}" if t in opts.remap else t for t in player.pubs)
        print(f"replaying {args.bag} ({names}) at rate {opts.rate:g}{' in a loop' if args.loop else ''}")
        if not player.wait_ready(lambda: bool(stop)):
            print("ERROR: subscribers did not appear" if not stop else "interrupted")
            return 1
        st = player.play(lambda: bool(stop))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if player is not None:
            player.destroy()
        rclpy.try_shutdown(context=ctx)
    total = sum(st.published.values())
    print(f"published {total} messages in {st.wall_time:.2f} s ({st.loops} loop(s)); max lag {st.max_lag:.3f} s")
    for topic, n in sorted(st.published.items()):
        print(f"  {topic}: {n}")
    return 1 if stop else 0


def _controller(args: argparse.Namespace) -> int:
    from . import scenario as scen
    from .controller_replay import ReplayError, replay_pure, replay_ros

    if args.out is None:
        print("ntzcb-sil replay --controller: --bag OUT is required")
        return 2
    if args.out.exists():
        print(f"ntzcb-sil replay: {args.out} exists already (bags are never overwritten)")
        return 2
    sets = scen.parse_sets(args.sets)
    try:
        res = (replay_pure if args.pure else replay_ros)(args.bag, args.out, sets)
    except ReplayError as e:
        print(f"ERROR: {e}")
        return 1
    print(f"controller replay ({'pure' if args.pure else 'ROS'}) of {args.bag}: {res.samples} samples, "
          f"{res.commands} commands, {res.declined} declined, {res.wall_time:.2f} s")
    print(f"bag: {res.out.resolve()}")
    print(f"compare: ntzcb-sil diff {args.bag} {res.out} --topics /amb/command")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from ntzcb_sim_node.config import ConfigError

    try:
        return _controller(args) if args.controller else _play(args)
    except (UnfinishedBagError, FileNotFoundError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        print(f"ntzcb-sil replay: {e}")
        return 2


def register(sub: Any) -> None:
    p = sub.add_parser("replay", help="republish a bag on its topics, or replay its sensors into a controller")
    p.add_argument("bag", type=Path)
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (0: as fast as possible)")
    p.add_argument("--loop", action="store_true", help="repeat until interrupted")
    p.add_argument("--start", type=float, default=None, help="start offset [s of bag time]")
    p.add_argument("--end", type=float, default=None, help="end offset [s of bag time]")
    p.add_argument("--topics", nargs="+", default=[], help="topics to replay (default: all)")
    p.add_argument("--clock", type=float, nargs="?", const=100.0, default=None, metavar="HZ",
                   help="publish /clock with the playback time at HZ (default 100; replaces the recorded /clock)")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO", help="publish FROM on TO")
    p.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                   help="wait until every topic has N subscribers before playing")
    p.add_argument("--delay", type=float, default=0.0, help="wall seconds to wait before playing")
    p.add_argument("--controller", action="store_true",
                   help="controller in the loop: feed the recorded sensors to a controller, record its commands")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="with --controller: override a recorded parameter (repeatable)")
    p.add_argument("--pure", action="store_true", help="with --controller: the controller core without ROS")
    p.add_argument("--bag", dest="out", type=Path, default=None, help="with --controller: output bag")
    p.set_defaults(handler=cmd_replay)
