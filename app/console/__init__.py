"""The browser operator console (viser): run, supervise and tune grasps live.

`add_arguments(parser)` and `run_console(args)` back `tacdexgrasp console`;
`run_replay(path, args)` backs `tacdexgrasp replay FILE.rrd`; `perf.run_console_bench()`
backs `tacdexgrasp perf console`. See server.py and replay.py for what the browser shows.
viser is imported only when a console or a replay actually starts.
"""

from app.console.options import add_arguments


def run_console(args) -> int:
    """Serve the console (blocking); see server.run_console."""
    from app.console.server import run_console as run

    return run(args)


def run_replay(path, args) -> int:
    """Serve a replay of a recording (blocking); see replay.run_replay."""
    from app.console.replay import run_replay as run

    return run(path, args)


__all__ = ["add_arguments", "run_console", "run_replay"]
